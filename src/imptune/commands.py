"""Sub-commands beyond ``simulate``: optimize, reproduce, compare (registered on import)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from imptune.cli import read_scenario, register, scenario_arg


def _options(text: str | None) -> dict | None:
    if text is None:
        return None
    try:
        value = json.loads(text)
    except json.JSONDecodeError as err:
        raise ValueError(
            f"--options: expected a JSON object like '{{\"n\": 20}}': {err}"
        ) from None
    if not isinstance(value, dict):
        raise ValueError("--options: expected a JSON object")
    return value


def _optimizer_names() -> str:
    from imptune.optim import available_optimizers

    return ", ".join(available_optimizers())


def _scale_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--dask",
        metavar="HOST:PORT",
        help="evaluate on a Dask cluster: its scheduler address HOST:PORT (or "
        "tcp://HOST:PORT), or 'local' for a cluster on this machine; an address that "
        "does not answer fails after 10 s",
    )
    p.add_argument(
        "--workers", type=int, help="local threads / local Dask workers (default: all cores)"
    )


# -- optimize ------------------------------------------------------------------------
def _optimize_args(p: argparse.ArgumentParser) -> None:
    p.epilog = f"optimizers (--optimizer): {_optimizer_names()}"
    p.add_argument(
        "--scenario",
        "-s",
        help="scenario TOML file or bundled name (default: paper; with --resume: the saved one)",
    )
    p.add_argument(
        "--optimizer",
        help=f"one of: {_optimizer_names()} (default: the scenario's tuning.optimizer)",
    )
    budget = p.add_mutually_exclusive_group()
    budget.add_argument("--iterations", type=int, help="iterations (default: tuning.iterations)")
    budget.add_argument("--evals", type=int, help="evaluation budget instead of iterations")
    p.add_argument("--seed", type=int, help="random seed (default: tuning.seed)")
    p.add_argument("--options", help="optimizer options as JSON, e.g. '{\"ngh\": 0.05}'")
    p.add_argument("--out", "-o", help="output folder (default: out/optimize)")
    p.add_argument(
        "--resume",
        metavar="DIR",
        help="continue the run saved in DIR (its scenario and settings unless given)",
    )
    _run_folder_args(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-figures", action="store_true", help="no PNG figures (saves ~2 s)")
    p.add_argument(
        "--certificate",
        action="store_true",
        help="also linearise the loop at the best gains: spectral radius and largest stable "
        "plate stiffness, into results.json (about 1 s on the paper scenario)",
    )
    _scale_args(p)


def _run_folder_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="replace a run already in the output folder (refused otherwise)",
    )
    p.add_argument(
        "--checkpoint-every",
        type=float,
        default=30.0,
        metavar="SECONDS",
        help="seconds between checkpoints (default: 30; also at the end and on Ctrl-C/SIGTERM)",
    )


def run_optimize(args: argparse.Namespace) -> int:
    from imptune.tuning import TuningSettings, tune

    if args.resume and (args.optimizer or args.seed is not None or args.options):
        raise ValueError(
            "--resume continues the saved optimizer, seed and options; drop --optimizer, "
            "--seed and --options (a new --iterations or --evals extends the run)"
        )
    if args.resume and args.out and Path(args.out).resolve() != Path(args.resume).resolve():
        raise ValueError("--resume DIR writes into DIR; drop --out (or give the same folder)")
    if args.resume and args.overwrite:
        raise ValueError("--overwrite starts a new run; it does not go with --resume")
    args.flag_names = {"out_dir": "--resume" if args.resume else "--out"}
    if args.resume and args.scenario is None:
        # resume what is saved there; a new budget may extend it
        from imptune.tuning.run import saved_run

        scenario, settings = saved_run(args.resume)
        if args.iterations is not None or args.evals is not None:
            settings = settings.with_budget(args.iterations, args.evals)
    else:
        scenario = read_scenario(args.scenario or "paper")
        settings = TuningSettings.from_scenario(
            scenario,
            args.optimizer,
            args.seed,
            args.iterations,
            args.evals,
            _options(args.options),
        )
    out = args.resume if args.resume is not None else (args.out or "out/optimize")
    r = tune(
        scenario,
        settings,
        out_dir=out,
        resume=bool(args.resume),
        overwrite=args.overwrite,
        dask=args.dask,
        workers=args.workers,
        progress=not args.no_progress,
        figures=not args.no_figures,
        checkpoint_every=args.checkpoint_every,
        certificate=args.certificate,
        warn_budget=True,
    )
    if r.already_complete:
        print(
            f"the run in {out} is already complete ({r.optimize.nit} iterations, "
            f"{r.optimize.nfev} evaluations); nothing was run or written. A larger "
            "--iterations or --evals extends it."
        )
    g = ", ".join(f"{v:.4g}" for v in r.x)
    law = scenario.controller.law
    if law != "impedance":  # name them: the other laws' gains are not k, b, i
        from imptune.controllers import law as control_law

        names = control_law(law).tuned(len(scenario.task.segments)).names
        if len(names) == len(r.x):
            g = ", ".join(f"{n} = {v:.4g}" for n, v in zip(names, r.x)) + f" ({law})"
    print(f"optimizer  {settings.optimizer} (seed {settings.seed}), {r.evaluator}")
    print(f"{'best gains' if r.recommended else 'UNSAFE    '} {g}")
    print(
        f"objective  {r.fun:.6g}  ({r.optimize.nfev} evaluations, {r.optimize.nit} iterations, "
        f"{r.elapsed_s:.1f} s)"
    )
    print(f"message    {r.optimize.message}")
    m = r.best_run.metrics
    print(f"force peaks {m['force_peak_max_n']:.2f} N / {m['force_peak_min_n']:.2f} N")
    _print_tradeoff(r)
    if r.stability is not None:
        c = r.stability
        print(
            f"stability  spectral radius {c.spectral_radius:.7f} at {len(c.points)} contact "
            f"point(s) ({'stable' if c.stable else 'UNSTABLE'}); largest stable plate "
            f"stiffness {c.max_stable_plate_stiffness:.4g} ({c.stable_stiffness_ratio:.4g} x)"
        )
    print_screen(r.screen)
    if not r.already_complete:
        figures = "" if args.no_figures else ", convergence.png and the best run's figures"
        if any(p.name == "report.html" for p in r.files):
            figures += "; report.html, the page to look at"
        print(f"wrote {out}/results.json, history.npz{figures}")
    if not r.recommended:
        print(
            "error: no searched point passes the safety screen; nothing is recommended "
            '(see the failed checks above and docs/tuning.md, "The safety screen")',
            file=sys.stderr,
        )
        return NOT_SAFE
    return 0


#: exit status of a command whose answer fails the safety screen
NOT_SAFE = 3


def print_screen(report) -> None:
    """The safety screen's verdicts, one line each (nothing with the screen off)."""
    if report is None:
        print("safety     not screened ([safety] enabled = false)")
        return
    for line in report.lines():
        print(line)


def _print_robust(r) -> None:
    """The robust objective's spread over the sampled worlds and their feasibility."""
    rb = r.robust
    how = f"CVaR {rb['cvar_alpha']:g}" if rb["reduce"] == "cvar" else rb["reduce"]
    sp = rb["spread"]
    print(
        f"robust     {how} over {rb['samples']} worlds (seed {rb['seed']}): "
        f"{rb['objective']:.6g}; "
        f"worlds min {sp['min']:.6g}, median {sp['median']:.6g}, max {sp['max']:.6g}"
    )
    if r.constraints:
        corners = f", {rb['corners']} of them corners of the laws' bounds" if rb["corners"] else ""
        print(
            f"worlds     {rb['feasible_worlds']} of {rb['samples'] + rb['corners']} meet every "
            f"limit (limits: {rb['constraints_mode']}{corners})"
        )
    worst = max(w["metrics"].get("rms_position_error_m", float("nan")) for w in rb["worlds"])
    print(f"worlds     worst RMS position error {worst * 1000:.1f} mm")


def _print_tradeoff(r) -> None:
    """Position error beside the claimed improvement, the limits, and the warnings."""
    from imptune.tuning.constraints import format_constraint_rows
    from imptune.tuning.tradeoff import position_text

    line = f"best       {position_text(r.best_run.metrics)}"
    if r.robust is not None:
        _print_robust(r)
        line += "  (nominal plate)"
        if r.start_run is not None and r.robust_start:
            gain = 100.0 * (1.0 - r.fun / r.robust_start)
            if r.recommended:
                line += f"  (robust objective {gain:+.1f} % better than the scenario's gains)"
            else:
                line += f"  (robust objective {gain:+.1f} % against the start, NOT SAFE)"
        print(line)
        if r.start_run is not None:
            print(f"start      {position_text(r.start_run.metrics)}  (nominal plate)")
    elif r.start_run is not None:
        s = r.start_run
        gain = 100.0 * (1.0 - r.fun / s.objective) if s.objective else float("nan")
        if r.best_run.diverged:
            line += "  (the run DIVERGED: its objective is the divergence penalty)"
        elif not r.recommended:
            line += f"  (objective {gain:+.1f} % against the scenario's gains, NOT SAFE)"
        else:
            line += f"  (objective {gain:+.1f} % better than the scenario's gains)"
        print(line)
        print(f"start      {position_text(s.metrics)}  (objective {s.objective:.6g})")
    else:
        print(line)
    if r.constraints:
        print(f"feasible   {'yes' if r.feasible else 'NO: a limit is not met'}")
        for row in format_constraint_rows(r.constraints):
            print(row)
    for text in r.warnings:
        print(f"warning: {text}")


register("optimize", "tune the gains (k, b, i) with an optimizer", _optimize_args, run_optimize)


# -- reproduce -------------------------------------------------------------------------
def _reproduce_args(p: argparse.ArgumentParser) -> None:
    scenario_arg(p)
    p.add_argument("--iterations", type=int, help="Bees Algorithm iterations (default: 1000)")
    p.add_argument("--seed", type=int, help="random seed (default: tuning.seed)")
    p.add_argument("--out", "-o", default="out/reproduce", help="output folder")
    p.add_argument(
        "--resume", action="store_true", help="continue the Bees Algorithm runs saved in --out"
    )
    p.add_argument(
        "--landscape",
        default="paper-landscape",
        help="scenario of the paper's optimisation, run into OUT/landscape (default: "
        "paper-landscape; 'none' to skip)",
    )
    _run_folder_args(p)
    p.add_argument("--no-progress", action="store_true")
    _scale_args(p)


def run_reproduce(args: argparse.Namespace) -> int:
    from imptune.reproduce import reproduce

    scenario = read_scenario(args.scenario)
    report = reproduce(
        scenario,
        out_dir=args.out,
        iterations=args.iterations,
        seed=args.seed,
        dask=args.dask,
        workers=args.workers,
        resume=args.resume,
        overwrite=args.overwrite,
        progress=not args.no_progress,
        checkpoint_every=args.checkpoint_every,
        landscape=None if args.landscape == "none" else read_scenario(args.landscape),
    )
    print(report.table())
    page = " and report.html" if (Path(args.out) / "report.html").is_file() else ""
    print(f"\nwrote {Path(args.out) / 'report.md'}{page} with figures")
    return 0


register(
    "reproduce",
    "the paper end to end: score its gains, run the Bees Algorithm, compare",
    _reproduce_args,
    run_reproduce,
)


# -- compare ---------------------------------------------------------------------------
def _compare_args(p: argparse.ArgumentParser) -> None:
    scenario_arg(p)
    p.add_argument(
        "--optimizers",
        default=None,
        help=f"comma-separated names from: {_optimizer_names()} (default: "
        f"{_DEFAULT_OPTIMIZERS}; with --laws one name, default the scenario's tuning.optimizer)",
    )
    p.add_argument(
        "--laws",
        default=None,
        help="compare control laws instead, each tuned by the same optimizer, budget and "
        "seeds: comma-separated from impedance, variable-impedance, admittance, hybrid, "
        "force-tracking (docs/controllers.md)",
    )
    p.add_argument("--seeds", type=int, default=10, help="runs per optimizer (seeds 0..N-1)")
    p.add_argument("--evals", type=int, default=640, help="evaluation budget per run")
    p.add_argument("--out", "-o", default="out/compare", help="output folder")
    p.add_argument("--no-progress", action="store_true")
    _scale_args(p)


_DEFAULT_OPTIMIZERS = "bees,pso,de,cmaes,nelder-mead,random"


def _names(text: str, flag: str) -> list[str]:
    names = [n.strip() for n in text.split(",")]
    if any(not n for n in names) and any(names):
        raise ValueError(f"{flag}: an empty name in {text!r}")
    return [n for n in names if n]


def run_compare(args: argparse.Namespace) -> int:
    from imptune.compare import compare

    scenario = read_scenario(args.scenario)
    if args.laws is not None:
        return _run_compare_laws(args, scenario)
    # an empty --optimizers is refused (compare names none given), not taken as the default
    given = _DEFAULT_OPTIMIZERS if args.optimizers is None else args.optimizers
    names = _names(given, "--optimizers")
    table = compare(
        scenario,
        names,
        seeds=args.seeds,
        evals=args.evals,
        out_dir=args.out,
        dask=args.dask,
        workers=args.workers,
        progress=not args.no_progress,
    )
    print(table.markdown())
    page = ", report.html" if (Path(args.out) / "report.html").is_file() else ""
    print(f"\nwrote {args.out}/compare.json, compare.md{page} and convergence.png")
    return 0


def _run_compare_laws(args: argparse.Namespace, scenario) -> int:
    from imptune.compare_laws import compare_laws

    optimizers = _names(args.optimizers, "--optimizers") if args.optimizers else [None]
    if len(optimizers) != 1:
        raise ValueError(
            f"--optimizers: --laws compares laws under one optimizer, got {optimizers}"
        )
    if args.dask is not None:
        raise ValueError("--dask: not with --laws (the laws are tuned locally)")
    table = compare_laws(
        scenario,
        _names(args.laws, "--laws"),
        optimizer=optimizers[0],
        seeds=args.seeds,
        evals=args.evals,
        out_dir=args.out,
        workers=args.workers,
        progress=not args.no_progress,
    )
    print(table.markdown())
    print(f"\nwrote {args.out}/compare-laws.json, compare-laws.md and forces.png")
    return 0


register(
    "compare",
    "every optimizer at the same evaluation budget on the scenario",
    _compare_args,
    run_compare,
)


# -- calibrate -------------------------------------------------------------------------
def _calibrate_args(p: argparse.ArgumentParser) -> None:
    scenario_arg(p)
    p.add_argument("--targets", "-t", required=True, help="calibration TOML (targets, parameters)")
    p.add_argument("--out", "-o", default="out/calibrate", help="output folder")
    p.add_argument("--no-progress", action="store_true")


def run_calibrate(args: argparse.Namespace) -> int:
    from imptune.calibration import calibrate, load_calibration

    scenario = read_scenario(args.scenario)
    spec = load_calibration(args.targets)
    res = calibrate(scenario, spec, out_dir=args.out, progress=not args.no_progress)
    best = res["results"][0]
    print(f"best variant {best['variant'] or '(none)'}  loss {best['loss']:.4g}")
    print("fitted: " + ", ".join(f"{k} = {v:.6g}" for k, v in best["fitted"].items()))
    print(f"{'':8s} {'what':48s} {'target':>10s} {'achieved':>10s} {'error':>8s}")
    for row in best["table"]:
        if row["met"] is None:  # a value target, judged by its error
            print(
                f"{row['kind']:8s} {row['what'][:48]:48s} {row['target']:10.2f} "
                f"{row['achieved']:10.2f} {row['error_percent']:+7.1f}%"
            )
        else:  # a landscape target: what it asks, what came out, met or not
            print(f"{row['kind']:8s} {row['what']}")
            print(f"{'':8s}   wanted {row['target_text']}; got {row['achieved_text']}: "
                  f"{'met' if row['met'] else 'NOT MET'}")  # fmt: skip
    scr = best.get("screen")
    if scr is not None:
        print(f"safety screen of the scenario's gains on the fitted scenario: {scr['verdict']}")
        for c in scr["checks"]:
            print(f"  {c['verdict'].upper():11s} {c['name']:20s} {c['detail']}")
    print(f"wrote {args.out}/calibrated.toml, calibration.md, calibration.json")
    return 0


register(
    "calibrate",
    "fit scenario parameters so simulated figures match targets",
    _calibrate_args,
    run_calibrate,
)


# -- sensitivity -----------------------------------------------------------------------
def _sensitivity_args(p: argparse.ArgumentParser) -> None:
    scenario_arg(p)
    p.add_argument(
        "--gains", "-g", default="79.17,32.41,6.65", help="k,b,i (default: paper optimum)"
    )
    p.add_argument(
        "--grid",
        type=int,
        default=41,
        help="points per axis of the (k, b) map (at most 1000: a million runs)",
    )
    p.add_argument("--out", "-o", default="out/sensitivity", help="output folder")


def run_sensitivity(args: argparse.Namespace) -> int:
    from imptune.cli import parse_gains
    from imptune.sensitivity import check_grid, sensitivity_study, sensitivity_table

    gains = parse_gains(args.gains)
    if gains.size != 3:
        raise ValueError("--gains: sensitivity takes three values k,b,i")
    check_grid(args.grid)
    scenario = read_scenario(args.scenario)
    data = sensitivity_study(scenario, gains, args.out, n_map=args.grid)
    print(f"objective at {gains.tolist()}: {data['objective']:.6g}")
    print(sensitivity_table(data))
    print(f"wrote {args.out}/sensitivity.json, sensitivity_sweeps.png, sensitivity_kb_map.png")
    return 0


register(
    "sensitivity",
    "one-at-a-time sweeps of the unknowns and gains, and a (k, b) map",
    _sensitivity_args,
    run_sensitivity,
)


# -- warmup ----------------------------------------------------------------------------
def _warmup_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "scenarios",
        nargs="*",
        default=["paper"],
        help="scenario files or bundled names (default: paper)",
    )
    p.add_argument(
        "--background",
        action="store_true",
        help="compile in a detached process and return at once (its log: --log)",
    )
    p.add_argument("--log", help="log file of --background (default: in the kernel cache)")


def run_warmup(args: argparse.Namespace) -> int:
    from imptune.sim.rollout import warm_up

    scenarios = [read_scenario(s) for s in args.scenarios]  # every one checked first
    if args.background:
        import subprocess

        from imptune.numba_setup import CACHE_DIR

        log = Path(args.log) if args.log else Path(CACHE_DIR or ".") / "warmup.log"
        try:
            log.parent.mkdir(parents=True, exist_ok=True)
            handle = log.open("a")
        except OSError as err:
            raise ValueError(f"--log: cannot write {log}: {err.strerror or err}") from None
        with handle:
            proc = subprocess.Popen(
                [sys.executable, "-m", "imptune", "warmup", *args.scenarios],
                stdout=handle, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                start_new_session=True,
            )  # fmt: skip
        print(f"compiling in the background (process {proc.pid}); log: {log}")
        return 0
    for name, sc in zip(args.scenarios, scenarios, strict=True):
        seconds = warm_up(sc, screen=True)
        print(f"{name}: kernels ready in {seconds:.1f} s")
    return 0


register(
    "warmup",
    "compile the kernels of scenarios ahead of their first run",
    _warmup_args,
    run_warmup,
)
