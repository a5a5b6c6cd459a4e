"""Sub-commands ``mujoco-params``, ``mujoco-export`` and ``mujoco-check``.

- ``mujoco-params``: MuJoCo contact parameters for a plate stiffness and damping;
- ``mujoco-export SCENARIO --out FILE.xml``: the scenario as an MJCF model;
- ``mujoco-check SCENARIO``: the scenario run in our kernel and in MuJoCo, side by side.
"""

from __future__ import annotations

import argparse

from imptune.cli.common import Command


def _args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--stiffness", type=float, required=True, help="plate stiffness K [N/m]")
    p.add_argument("--damping", type=float, required=True, help="plate damping B [N s/m]")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument(
        "--invweight",
        type=float,
        help="MuJoCo's body_invweight0[body, 0] of the pressing body [1/kg]",
    )
    src.add_argument(
        "--mjcf", help="an MJCF model: read the pressing body's inverse weight from it"
    )
    p.add_argument("--body", help="with --mjcf: the body that presses on the plate")
    p.add_argument(
        "--impedance",
        type=float,
        default=None,
        help="constant impedance (default 1e-4, MuJoCo's floor)",
    )
    p.set_defaults(flag_names={"invweight": "--invweight", "mjcf": "--mjcf", "body": "--body",
                               "stiffness": "--stiffness", "damping": "--damping",
                               "impedance": "--impedance"})  # fmt: skip


def run(args: argparse.Namespace) -> int:
    from imptune.bridges.mujoco_bridge import MIN_IMPEDANCE, body_invweight, contact_parameters
    from imptune.infra.errors import InputError

    if args.mjcf is not None:
        if not args.body:
            raise InputError("body", "give the pressing body's name with --mjcf")
        invweight = body_invweight(args.mjcf, args.body)
        source = f"body_invweight0 of {args.body!r} in {args.mjcf}"
    else:
        invweight, source = args.invweight, "given"
    impedance = MIN_IMPEDANCE if args.impedance is None else args.impedance
    c = contact_parameters(args.stiffness, args.damping, invweight, impedance)
    print(f"plate: K = {args.stiffness:g} N/m, B = {args.damping:g} N s/m")
    print(f"inverse weight w = {invweight:.10g} 1/kg ({source}); impedance I = {impedance:g}")
    print(f"solref = {c.solref[0]:.10g} {c.solref[1]:.10g}    (-K (1-I) w, -B (1-I) w)")
    print("solimp = " + " ".join(f"{x:.10g}" for x in c.solimp))
    print(f"MJCF, on both geoms of the contact (or a <pair>): {c.mjcf_attributes()}")
    return 0


PARAMS = Command(
    "MuJoCo solref/solimp that make a contact act as a Kelvin-Voigt plate (docs/mujoco.md)",
    _args,
    run,
)


def _mujoco_flags(**extra: str) -> dict[str, str]:
    return {"scenario": "SCENARIO", "impedance": "--impedance", **extra}


def _scenario_positional(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "scenario", metavar="SCENARIO", help="scenario TOML file, or a bundled one's name (paper)"
    )


def _export_args(p: argparse.ArgumentParser) -> None:
    _scenario_positional(p)
    p.add_argument("--out", "-o", required=True, help="the MJCF file to write (FILE.xml)")
    p.add_argument(
        "--impedance",
        type=float,
        default=None,
        help="the contact's constant solimp impedance (default 1e-4, MuJoCo's floor)",
    )
    p.add_argument("--overwrite", action="store_true", help="replace an existing --out file")
    p.set_defaults(flag_names=_mujoco_flags(out="--out", overwrite="--overwrite"))


def _needs_mujoco() -> None:
    """MuJoCo missing: one clear error line (the CLI prints ValueErrors as such)."""
    from imptune.bridges.mujoco_bridge import import_mujoco

    try:
        import_mujoco()
    except ImportError as err:
        raise ValueError(str(err)) from None


def run_export(args: argparse.Namespace) -> int:
    from pathlib import Path

    from imptune.bridges.mujoco_bridge import MIN_IMPEDANCE
    from imptune.bridges.mujoco_export import export_scenario
    from imptune.infra.errors import InputError
    from imptune.infra.runfolder import check_output_file, write_output_file

    _needs_mujoco()
    out = Path(args.out)
    if out.suffix.lower() != ".xml":
        raise InputError("out", f"expected an .xml file name, got {args.out!r}")
    if out.exists() and not args.overwrite:
        raise InputError("out", f"{out} exists; give --overwrite to replace it")
    check_output_file(out, "out")
    impedance = MIN_IMPEDANCE if args.impedance is None else args.impedance
    scene = export_scenario(args.scenario, impedance=impedance)
    model = scene.compile()
    # never a half-written model under the name, and no temporary file left on failure
    write_output_file(out, scene.xml, "out")
    for note in scene.notes:
        print(f"note: {note}")
    print(
        f"wrote {out}: {model.njnt} joints, {model.nu} motors, tool site 'tool', surface geom "
        f"'surface' (MuJoCo {_mujoco_version()} compiles it)"
    )
    return 0


def _mujoco_version() -> str:
    from imptune.bridges.mujoco_bridge import import_mujoco

    return str(import_mujoco().__version__)


def _check_args(p: argparse.ArgumentParser) -> None:
    _scenario_positional(p)
    p.add_argument(
        "--gains", "-g",
        help="the gains of the scenario's law; impedance: k,b,i or 9 per-axis values "
        "(default: the scenario's)",
    )  # fmt: skip
    p.add_argument(
        "--duration",
        type=float,
        default=None,
        help="simulate only the first DURATION seconds [s] (default: the whole task)",
    )
    p.add_argument(
        "--impedance",
        type=float,
        default=None,
        help="the contact's constant solimp impedance (default 1e-4, MuJoCo's floor)",
    )
    p.set_defaults(flag_names=_mujoco_flags(gains="--gains", duration="--duration"))


def run_check(args: argparse.Namespace) -> int:
    from imptune.bridges.mujoco_run import compare
    from imptune.cli.common import parse_gains
    from imptune.scenario import as_scenario

    _needs_mujoco()
    scenario = as_scenario(args.scenario)
    # the gains of the scenario's law (impedance: k,b,i or 9 per-axis values)
    gains = parse_gains(args.gains, scenario=scenario) if args.gains is not None else None
    from imptune.bridges.mujoco_bridge import MIN_IMPEDANCE

    impedance = MIN_IMPEDANCE if args.impedance is None else args.impedance
    result = compare(scenario, gains, duration=args.duration, impedance=impedance)
    for note in result.notes:
        print(f"note: {note}")
    print(
        f"{result.steps} steps, same scenario, gains and plan in both (MuJoCo {_mujoco_version()})"
    )
    print(result.table())
    return 1 if result.diverged else 0


EXPORT = Command(
    "write a scenario as an MJCF model: robot, tool site, surface, contact (docs/mujoco.md)",
    _export_args,
    run_export,
)
CHECK = Command(
    "run a scenario in our kernel and in MuJoCo; objective, force peak, RMS error side by side",
    _check_args,
    run_check,
)
