"""Sub-command ``mujoco-params``: MuJoCo contact parameters for a plate (registered on import)."""

from __future__ import annotations

import argparse

from imptune.cli import register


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
    from imptune.errors import InputError
    from imptune.mujoco_bridge import MIN_IMPEDANCE, body_invweight, contact_parameters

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


register(
    "mujoco-params",
    "MuJoCo solref/solimp that make a contact act as a Kelvin-Voigt plate (docs/robots.md)",
    _args,
    run,
)
