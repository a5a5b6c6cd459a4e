"""Benchmark: a newcomer's fresh install, then the first and second ``imptune simulate``.

For each checkout (default: this one) it copies the tree, builds its wheel
(``pip wheel --no-deps``, which runs the kernel prebuild of ``setup.py``
where the checkout has one), installs it into a new virtualenv (the
dependencies from pip's cache or the package index), and then, with an empty
home and no cache variables set, runs ``imptune simulate`` twice on the paper
scenario (figures included) and ``imptune reproduce --scenario
paper-calibrated`` once when asked. It prints wall and CPU seconds of each
step (CPU of the child processes, from ``resource``), so checkouts can be
compared in one run. Measures, never asserts.

Usage::

    python benchmarks/bench_fresh_install.py [--checkout PATH ...] [--reproduce]
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
IGNORED = shutil.ignore_patterns(".git", ".venv", "venv", "build", "dist", "*.egg-info",
                                 "__pycache__", ".pytest_cache", ".ruff_cache", "out")  # fmt: skip


def _timed(cmd: list[str], env: dict[str, str] | None = None) -> tuple[float, float]:
    """Wall and CPU seconds (children's user + system) of ``cmd``; raises if it fails."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    res = subprocess.run(cmd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t
    if res.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{res.stdout[-2000:]}\n{res.stderr[-2000:]}")
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def fresh_install(checkout: Path, reproduce: bool) -> list[tuple[str, float, float]]:
    rows = []
    with tempfile.TemporaryDirectory(prefix="imptune-fresh-install-") as tmp:
        tree, wheels, venv, home = (Path(tmp) / n for n in ("tree", "wheels", "venv", "home"))
        shutil.copytree(checkout, tree, ignore=IGNORED)
        home.mkdir()
        rows.append(("build the wheel", *_timed(
            [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(wheels),
             str(tree)])))  # fmt: skip
        _timed([sys.executable, "-m", "venv", str(venv)])
        pip = str(venv / "bin" / "pip")
        wheel = str(next(wheels.glob("*.whl")))
        rows.append(("install it and its dependencies", *_timed([pip, "install", "-q", wheel])))
        env = {k: v for k, v in os.environ.items()
               if k not in ("XDG_CACHE_HOME", "NUMBA_CACHE_DIR", "IMPTUNE_CACHE_DIR",
                            "PYTHONPATH", "VIRTUAL_ENV")}  # fmt: skip
        env |= {"HOME": str(home), "PATH": f"{venv / 'bin'}{os.pathsep}{env.get('PATH', '')}"}
        cli = str(venv / "bin" / "imptune")
        for label in ("first imptune simulate", "second imptune simulate"):
            out = Path(tmp) / label.replace(" ", "-")
            rows.append((label, *_timed([cli, "simulate", "--out", str(out)], env)))
        if reproduce:
            out = str(Path(tmp) / "reproduce")
            rows.append(("then imptune reproduce --scenario paper-calibrated", *_timed(
                [cli, "reproduce", "--scenario", "paper-calibrated", "--out", out,
                 "--no-progress"], env)))  # fmt: skip
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkout", action="append", type=Path,
                    help="a checkout to measure (repeatable; default: this one)")  # fmt: skip
    ap.add_argument("--reproduce", action="store_true",
                    help="also time the README's reproduce command afterwards")  # fmt: skip
    args = ap.parse_args(argv)
    checkouts = args.checkout or [ROOT]
    for checkout in checkouts:
        if not (checkout / "pyproject.toml").is_file():
            ap.error(f"--checkout: {checkout} has no pyproject.toml")
    print("| checkout | step | wall [s] | CPU [s] |")
    print("|---|---|---:|---:|")
    for checkout in checkouts:
        for step, wall, cpu in fresh_install(checkout.resolve(), args.reproduce):
            print(f"| {checkout} | {step} | {wall:.1f} | {cpu:.1f} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
