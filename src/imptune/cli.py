"""The ``imptune`` command line.

Every sub-command reads a scenario (``--scenario FILE``, default: the
bundled ``paper`` scenario), prints what it measured and writes its files
into ``--out DIR``. Bad input ends with one ``error:`` line naming the
field, and exit status 2.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence

import numpy as np

from imptune.scenario import Scenario, ScenarioError, as_scenario

COMMANDS: dict[str, tuple[Callable[[argparse.ArgumentParser], None], Callable, str]] = {}


def register(
    name: str,
    help: str,
    configure: Callable[[argparse.ArgumentParser], None],
    run: Callable[[argparse.Namespace], int | None],
) -> None:
    """Add a sub-command: ``configure(parser)`` declares its options, ``run(args)`` runs it."""
    if name in COMMANDS:
        raise ValueError(f"command {name!r} is already registered")
    COMMANDS[name] = (configure, run, help)


def scenario_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--scenario",
        "-s",
        default="paper",
        help="scenario TOML file, or the name of a bundled one (default: paper)",
    )


def read_scenario(spec: str) -> Scenario:
    return as_scenario(spec)


def parse_gains(text: str) -> np.ndarray:
    try:
        vals = np.array([float(v) for v in text.replace(" ", "").split(",") if v != ""])
    except ValueError:
        raise ValueError(
            f"--gains: expected numbers like 238.84,49.62,10.66, got {text!r}"
        ) from None
    if vals.size not in (3, 9):
        raise ValueError(f"--gains: expected 3 values (k,b,i) or 9 per-axis, got {vals.size}")
    return vals


def _simulate_args(p: argparse.ArgumentParser) -> None:
    scenario_arg(p)
    p.add_argument("--gains", "-g", help="k,b,i (default: the scenario's controller.gains)")
    p.add_argument("--out", "-o", default="out/simulate", help="output folder")
    p.add_argument("--no-figures", action="store_true", help="write CSV and JSON only")


def run_simulate(args: argparse.Namespace) -> int:
    from imptune.sim import simulate

    scenario = read_scenario(args.scenario)
    gains = parse_gains(args.gains) if args.gains else None
    result = simulate(scenario, gains)
    for note in result.notes:
        print(f"note: {note}")
    print(result.summary())
    written = result.save(args.out, figures=not args.no_figures)
    print(f"wrote {len(written)} files to {args.out}/: " + ", ".join(p.name for p in written))
    return 1 if result.diverged else 0


register(
    "simulate",
    "simulate one gain vector; print metrics, write CSV and figures",
    _simulate_args,
    run_simulate,
)


def build_parser() -> argparse.ArgumentParser:
    from imptune import __version__

    parser = argparse.ArgumentParser(
        prog="imptune",
        description="Simulate impedance-controlled robots pushing on surfaces and tune the gains.",
    )
    parser.add_argument("--version", action="version", version=f"imptune {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    for name, (configure, _run, help_text) in COMMANDS.items():
        configure(sub.add_parser(name, help=help_text, description=help_text))
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    _load_commands()
    parser = build_parser()
    args = parser.parse_args(argv)
    _configure, run, _help = COMMANDS[args.command]
    try:
        return int(run(args) or 0)
    except (ScenarioError, ValueError, OSError) as err:
        msg = str(err).strip()
        print(f"error: {msg}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


def _load_commands() -> None:
    """Import the modules that register further sub-commands."""
    import importlib

    for mod in ("imptune.commands", "imptune.commands_gains"):
        try:
            importlib.import_module(mod)
        except ModuleNotFoundError as err:
            if err.name != mod:
                raise


if __name__ == "__main__":  # pragma: no cover
    # run the registry of the imported module, not of this __main__ copy
    from imptune.cli import main as _main

    sys.exit(_main())
