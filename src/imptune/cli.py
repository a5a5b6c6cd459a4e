"""The ``imptune`` command line.

Every sub-command reads a scenario (``--scenario FILE``, default: the
bundled ``paper`` scenario), prints what it measured and writes its files
into ``--out DIR``. Bad input ends with one ``error:`` line naming the
field, and exit status 2.
"""

from __future__ import annotations

import argparse
import re
import sys
import warnings
from collections.abc import Callable, Sequence

import numpy as np

from imptune.errors import EvaluationError, InputError, RunInterrupted
from imptune.gains import layout_for
from imptune.scenario import Scenario, ScenarioError, as_scenario

#: library argument -> the flag a user types (a command may override, see ``flag_names``)
FLAG_NAMES = {
    "scenario": "--scenario",
    "gains": "--gains",
    "out_dir": "--out",
    "resume_dir": "--resume",
    "resume": "--resume",
    "optimizer": "--optimizer",
    "optimizers": "--optimizers",
    "options": "--options",
    "iterations": "--iterations",
    "max_iter": "--iterations",
    "evals": "--evals",
    "max_evals": "--evals",
    "seed": "--seed",
    "seeds": "--seeds",
    "workers": "--workers",
    "dask": "--dask",
    "n_map": "--grid",
    "targets": "--targets",
    "checkpoint_every": "--checkpoint-every",
    "overwrite": "--overwrite",
    # export and pareto (commands_gains.py)
    "results": "--results",
    "format": "--format",
    "mass": "--mass",
    "accept_unsafe": "--accept-unsafe",
    "pop_size": "--pop",
    "generations": "--generations",
    "rule": "--pick",
}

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


def parse_gains(text: str, flag: str = "--gains", scenario: Scenario | None = None) -> np.ndarray:
    """``k,b,i`` or 9 per-axis values; an empty or missing value is an error, never a default.

    With ``scenario``: the gains of its ``controller.law`` (imptune.controllers).
    """
    law = scenario.controller.law if scenario is not None else "impedance"
    example = "like 238.84,49.62,10.66 (k,b,i) or 9 per-axis values"
    if law != "impedance":
        from imptune.controllers import law as control_law

        names = control_law(law).tuned(len(scenario.task.segments)).names
        example = f"for controller.law = {law!r}: {','.join(names)}"
    parts = [v.strip() for v in text.split(",")]
    if "_" in text:  # float() reads 1_0 as 10: not a number anyone writes by intent
        raise ValueError(f"{flag}: expected numbers {example}, got {text!r}")
    if not text.strip():
        raise ValueError(f"{flag}: empty; expected numbers {example}")
    if any(v == "" for v in parts):
        raise ValueError(f"{flag}: an empty value in {text!r}; expected numbers {example}")
    try:
        vals = np.array([float(v) for v in parts])
    except ValueError:
        raise ValueError(f"{flag}: expected numbers {example}, got {text!r}") from None
    if not np.all(np.isfinite(vals)):
        raise ValueError(f"{flag}: must be finite numbers, got {text!r}")
    if law == "impedance":
        layout_for(vals.size, flag)
    else:
        from imptune.controllers import check_count

        check_count(law, vals.size, len(scenario.task.segments), flag)
    if np.any(vals < 0):
        raise ValueError(f"{flag}: must be >= 0 (k, b and i are physical gains), got {text!r}")
    return vals


def _simulate_args(p: argparse.ArgumentParser) -> None:
    scenario_arg(p)
    p.add_argument(
        "--gains",
        "-g",
        help="k,b,i, or the gains of the scenario's controller.law "
        "(default: the scenario's controller.gains)",
    )
    p.add_argument("--out", "-o", default="out/simulate", help="output folder")
    p.add_argument(
        "--no-figures", action="store_true", help="write CSV and JSON only (no PNG, no page)"
    )
    p.add_argument(
        "--video",
        action="store_true",
        help="also write arm.gif: the arm and its force, animated (imageio; takes seconds)",
    )


def run_simulate(args: argparse.Namespace) -> int:
    from imptune.sim import simulate

    scenario = read_scenario(args.scenario)
    gains = parse_gains(args.gains, scenario=scenario) if args.gains is not None else None
    if args.video:
        from imptune.report import video

        if not video.available():
            raise ValueError(f"--video: {video.INSTALL_HINT}")
    result = simulate(scenario, gains)
    for note in result.notes:
        print(f"note: {note}")
    print(result.summary())
    for text in result.warnings:
        print(f"warning: {text}")
    from imptune.runfolder import locked, staged
    from imptune.safety import screen

    report = screen(result) if scenario.safety.enabled else None
    if report is not None:
        print("\n".join(report.lines()))
    with locked(args.out, "simulate"), staged(args.out) as stage:
        written = result.save(stage, figures=not args.no_figures, screen=report)
        if not args.no_figures:
            from imptune.report import write_report

            written += write_report(stage, "simulate", result, screen=report)
        if args.video:
            written.append(video.write_gif(result, stage / video.GIF_NAME))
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
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Simulate impedance-controlled robots pushing on surfaces and tune the gains.",
    )
    parser.add_argument("--version", action="version", version=f"imptune {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    for name, (configure, _run, help_text) in COMMANDS.items():
        configure(
            sub.add_parser(
                name,
                help=help_text,
                description=help_text,
                formatter_class=argparse.RawDescriptionHelpFormatter,
            )
        )
    return parser


def _empty_option(args: argparse.Namespace) -> str | None:
    """The first option given as an empty text (``--out=``): never read as a default."""
    own_message = {"gains", "optimizers", "options", "command"}  # they explain themselves
    for key, value in vars(args).items():
        if isinstance(value, str) and not value.strip() and key not in own_message:
            return "--" + key.replace("_", "-")
    return None


def flag_for(args: argparse.Namespace, argument: str) -> str:
    """The flag that set a library argument in this command."""
    return getattr(args, "flag_names", {}).get(argument) or FLAG_NAMES.get(argument, argument)


def main(argv: Sequence[str] | None = None) -> int:
    _load_commands()
    parser = build_parser()
    args = parser.parse_args(argv)
    _configure, run, _help = COMMANDS[args.command]
    empty = _empty_option(args)
    if empty is not None:
        print(f"error: {empty}: empty; give a value (see imptune {args.command} --help)",
              file=sys.stderr)  # fmt: skip
        return 2
    # warnings (NumPy's among them) are held back: none is printed before a
    # clean error; after a successful command each is shown once, as a note
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            status = int(run(args) or 0)
        except InputError as err:
            # other arguments a message mentions are written `name`: flags here too
            text = re.sub(
                r"`([a-z_]+)`",
                lambda m: flag_for(args, m.group(1)) if m.group(1) in FLAG_NAMES else m.group(0),
                err.message,
            )
            print(f"error: {flag_for(args, err.argument)}: {text}", file=sys.stderr)
            return 2
        except (ScenarioError, ValueError, OSError) as err:
            print(f"error: {str(err).strip()}", file=sys.stderr)
            return 2
        except EvaluationError as err:
            print(f"error: {err}; a run resumes from its last checkpoint", file=sys.stderr)
            return 1
        except RunInterrupted as err:
            again = f"--resume {err.out_dir}" if args.command == "optimize" else "--resume"
            print(f"{err}; the same command with {again} continues it",
                  file=sys.stderr)  # fmt: skip
            return 130
        except KeyboardInterrupt:
            print("interrupted", file=sys.stderr)
            return 130
    for text in dict.fromkeys(str(w.message) for w in caught):
        print(f"note: {text}", file=sys.stderr)
    return status


def _load_commands() -> None:
    """Import the modules that register further sub-commands."""
    import importlib

    for mod in (
        "imptune.commands",
        "imptune.commands_gains",
        "imptune.commands_mujoco",
        "imptune.commands_identify",
        "imptune.report.commands",
    ):
        try:
            importlib.import_module(mod)
        except ModuleNotFoundError as err:
            if err.name != mod:
                raise


if __name__ == "__main__":  # pragma: no cover
    # run the registry of the imported module, not of this __main__ copy
    from imptune.cli import main as _main

    sys.exit(_main())
