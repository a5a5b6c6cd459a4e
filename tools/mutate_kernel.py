#!/usr/bin/env python
"""Mutation testing of the compiled kernel: single-point source changes the suite must catch.

Mutation tools for Python (cosmic-ray, mutmut) rewrite the AST and rerun the
tests per mutant; for a Numba kernel each mutant also costs a compile, and
most of their automatic mutants are noise there. This script applies a short
hand-written table of *meaningful* single-point changes instead (a sign, an
index, a weight, a window, an update order), one at a time, to a copy of the
source tree, runs chosen test suites against each, and reports which mutants
each suite killed (a suite kills a mutant when pytest fails or times out).

Safety: the working tree is never modified. The tree (``src``, ``tests``,
``pyproject.toml``) is copied to a temporary folder, mutants are applied to
the copy, and tests run with ``PYTHONPATH`` pointing at the copy and a private
``NUMBA_CACHE_DIR``; imptune names its cache folder after a hash of the kernel
sources (``imptune.infra.numba_setup``), so every mutant compiles afresh, and the
mutated module's cache files are deleted as well.
Several suites share one compile per mutant.

Re-pointing after a rewrite: every mutant is ``(file, exact old text, new
text, description)``; the old text must occur exactly once in the file (the
script refuses to run otherwise and says which entry is stale). Edit
``MUTANTS`` to follow the new code.

Usage (from the repository root; CPU hungry, one run at a time)::

    python tools/mutate_kernel.py                       # the default suite, all mutants
    python tools/mutate_kernel.py --list                # the table, checked against the source
    python tools/mutate_kernel.py --only 3 7 --timeout 300
    python tools/mutate_kernel.py --suite new="tests/test_kernel_vs_reference.py" \\
        --suite old@3c969f2="tests/test_simulation.py tests/test_closed_form.py"

``--suite NAME[@REV]=FILES`` names a suite; with ``@REV`` its test files are
taken from that git revision (to score the suite as it was before a change).
Results go to stdout and, with ``--json``, to a file.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
KERNEL = "src/imptune/sim/kernel.py"
LAWS = "src/imptune/sim/laws.py"
VECMATH = "src/imptune/infra/vecmath.py"
CONTROLLERS = "src/imptune/controllers"

# (file, exact old text, new text, description); the old text must be unique in the file
MUTANTS: list[tuple[str, str, str, str]] = [
    # --- step laws (sim/laws.py, vecmath.py)
    (LAWS, "return (force / k) ** (1.0 / expo)", "return (force / k) ** expo",
     "virtual trajectory: Hunt-Crossley deflection exponent inverted"),
    (f"{CONTROLLERS}/common.py", "return deflection + (force / kn if kn > 0.0 else 0.0)",
     "return deflection - (force / kn if kn > 0.0 else 0.0)",
     "virtual trajectory: controller deflection subtracted"),
    (LAWS, "return -mu * fn / math.sqrt(", "return mu * fn / math.sqrt(",
     "friction pushes along the sliding velocity"),
    (LAWS, "f = k * depth + c * rate", "f = k * depth - c * rate",
     "Kelvin-Voigt damping sign flipped"),
    (LAWS, "return f if ((depth > CONTACT_DEPTH_TOL) & (f > 0.0)) else 0.0",
     "return f if (depth > CONTACT_DEPTH_TOL) else 0.0", "plate may pull"),
    (VECMATH, "    if quadrant >= 2.0:\n", "    if quadrant > 2.0:\n",
     "sine sign wrong in the third quadrant"),
    # --- control law
    (f"{CONTROLLERS}/impedance.py", "g[l] * nx * nx + g[stride + l] * ny * ny",
     "g[l] * nx * nx + g[l] * ny * ny",
     "normal stiffness: y axis reads the x gain"),
    (f"{CONTROLLERS}/impedance.py", "e2 = (xd[2] - off * nz) - p[2]\n    w[E * stride + l]",
     "e2 = (xd[2] + off * nz) - p[2]\n    w[E * stride + l]",
     "virtual trajectory offset above the surface (z)"),
    (f"{CONTROLLERS}/impedance.py", "g[4 * stride + l] * (vd[1] - v[1])",
     "g[4 * stride + l] * (vd[1] + v[1])",
     "damping sign on y"),
    (f"{CONTROLLERS}/impedance.py", "+ g[8 * stride + l] * w[(INTEG + 2) * stride + l] + ff[2])",
     "+ g[8 * stride + l] * w[(INTEG + 2) * stride + l] - ff[2])",
     "force feed-forward sign on z"),
    (KERNEL, "u_meas += w[(DYN + M0 + i * n + j) * LANES + l] * qdd_d[j]",
     "u_meas += w[(DYN + M0 + i * n + j) * LANES + l] * qdd_d[i]",
     "measured feed-forward: wrong acceleration index"),
    (KERNEL, "u = pick(mode == FF_GRAVITY, w[(DYN + G0 + i) * LANES + l], u)",
     "u = pick(mode == FF_GRAVITY, w[(DYN + H0 + i) * LANES + l], u)",
     "gravity feed-forward includes Coriolis"),
    (KERNEL, "w[(TAU + i) * LANES + l] = lim if t > lim else t", "w[(TAU + i) * LANES + l] = t",
     "torque clipped only from below"),
    # --- dynamics and contact
    (KERNEL, "acc = (w[(TAU + i) * LANES + l] - w[(DYN + H0 + i) * LANES + l]) + (",
     "acc = (w[(TAU + i) * LANES + l] + w[(DYN + H0 + i) * LANES + l]) + (",
     "bias torque added instead of subtracted"),
    (KERNEL, "w[(DYN + J0 + i) * LANES + l] * fx + w[(DYN + J0 + n + i) * LANES + l] * fy",
     "w[(DYN + J0 + i) * LANES + l] * fy + w[(DYN + J0 + n + i) * LANES + l] * fx",
     "plate force: x and y swapped in J^T f"),
    (KERNEL, "fx = fn * nx + s * t0", "fx = fn * nx", "friction dropped on x"),
    (KERNEL, "acc -= w[(CH + kk * n + i) * LANES + l] * w[(QDD + kk) * LANES + l]",
     "acc += w[(CH + kk * n + i) * LANES + l] * w[(QDD + kk) * LANES + l]",
     "Cholesky back substitution sign"),
    (KERNEL, "v1 += w[(DYN + J0 + n + i) * LANES + l] * z",
     "v1 += w[(DYN + J0 + i) * LANES + l] * z",
     "end-point velocity: y row of J reads the x row"),
    (KERNEL, "w[d + 15 * LANES] = M01", "w[d + 15 * LANES] = M02",
     "closed form: M[1, 0] reads M[0, 2]"),
    (KERNEL, "w[d + 21 * LANES] = c0 + g0", "w[d + 21 * LANES] = c0 - g0",
     "closed form: gravity subtracted in h"),
    (KERNEL, "w[(DYN + J0 + r * n + i) * LANES + l] = J[r, i]",
     "w[(DYN + J0 + r * n + i) * LANES + l] = -J[r, i]", "generic path: Jacobian negated"),
    # --- objective, integrator, divergence
    (KERNEL, "term = wp * (d0 * d0 + d1 * d1 + d2 * d2) + wf * (ferr * ferr)",
     "term = wp * (d0 * d0 + d1 * d1) + wf * (ferr * ferr)", "eq. 17 drops the z error"),
    (KERNEL, "w[OBJ * LANES + l] += term if live else 0.0", "w[OBJ * LANES + l] += term",
     "objective counts a singular step"),
    (KERNEL, "w[vi * LANES + l] += dt * w[(KV + i) * LANES + l]\n"
             "                    w[qi * LANES + l] += dt * w[vi * LANES + l]",
     "w[qi * LANES + l] += dt * w[vi * LANES + l]\n"
     "                    w[vi * LANES + l] += dt * w[(KV + i) * LANES + l]",
     "explicit instead of semi-implicit Euler"),
    (KERNEL, "+ 2.0 * w[(KQ + 2 * n + i) * LANES + l] + w[(KQ + 3 * n + i) * LANES + l]",
     "+ 1.0 * w[(KQ + 2 * n + i) * LANES + l] + w[(KQ + 3 * n + i) * LANES + l]",
     "RK4 weight of stage 3 in q"),
    (KERNEL, "a = 0.0 if stage == 0 else (0.5 * dt if stage < 3 else dt)",
     "a = 0.0 if stage == 0 else (0.5 * dt if stage < 2 else dt)", "RK4 stage step"),
    (KERNEL, "    def path(law, reference_error, path_error):\n        return path_error",
     "    def path(law, reference_error, path_error):\n        return reference_error",
     "integral on the reference error (winds up under a virtual trajectory)"),
    (KERNEL, "c = TOO_FAST if (finite and abs(xv) > run.max_speed) else c",
     "c = TOO_FAST if (finite and i < n - 1 and abs(xv) > run.max_speed) else c",
     "speed limit skips the last joint"),
    (KERNEL, "objective[l] = run.penalty * (2.0 - steps[l] / S)",
     "objective[l] = run.penalty * (1.0 + steps[l] / S)",
     "penalty prefers diverging sooner"),
    (KERNEL, "steps[l] = s if status[l] == SINGULAR else s + 1", "steps[l] = s + 1",
     "singular step counted as completed"),
    (KERNEL, "rec.xr[s, r] = w[(E + r) * LANES] + w[(DYN + r) * LANES]",
     "rec.xr[s, r] = w[(E + r) * LANES]", "recorded reference is the error"),
    # --- per-axis gains of the impedance law (issue 30)
    (f"{CONTROLLERS}/impedance.py", "f1 = (g[stride + l] * e1", "f1 = (g[l] * e1",
     "y stiffness reads the x gain"),
    (f"{CONTROLLERS}/impedance.py", "+ g[7 * stride + l] * w[(INTEG + 1) * stride + l] + ff[1])",
     "+ g[6 * stride + l] * w[(INTEG + 1) * stride + l] + ff[1])",
     "y integral gain reads the x gain"),
    (f"{CONTROLLERS}/impedance.py", "g[5 * stride + l] * (vd[2] - v[2])",
     "g[4 * stride + l] * (vd[2] - v[2])",
     "z damping reads the y gain"),
    # --- the other control laws (controllers/*.py and their gains in the kernel)
    (f"{CONTROLLERS}/variable_impedance.py",
     "bd = blended(g[(3 * a + 1) * stride + l], g[(3 * b + 1) * stride + l], beta)",
     "bd = blended(g[(3 * a + 1) * stride + l], g[(3 * a + 1) * stride + l], beta)",
     "variable impedance: damping never blends to the new segment's"),
    (f"{CONTROLLERS}/variable_impedance.py", "    return ga + beta * (gb - ga)",
     "    return gb + beta * (gb - ga)", "variable impedance: blend starts from the new gains"),
    (f"{CONTROLLERS}/common.py", "    return x * x * (3.0 - 2.0 * x)", "    return x",
     "smoothstep is linear"),
    (f"{CONTROLLERS}/admittance.py", "z, zd = step(g[l], g[stride + l], g[2 * stride + l], z0",
     "z, zd = step(g[l], g[2 * stride + l], g[stride + l], z0",
     "admittance: d_a and k_a swapped"),
    (f"{CONTROLLERS}/admittance.py",
     "after it.\"\"\"\n    acc = (force_error - d_a * zd - k_a * z) / m_a",
     "after it.\"\"\"\n    acc = (force_error - d_a * zd + k_a * z) / m_a",
     "admittance: virtual spring pushes away"),
    (f"{CONTROLLERS}/hybrid.py",
     "u, fn_cmd = normal_command(g[2 * stride + l], g[3 * stride + l],",
     "u, fn_cmd = normal_command(g[3 * stride + l], g[2 * stride + l],",
     "hybrid: kf and ki swapped"),
    (f"{CONTROLLERS}/hybrid.py",
     "clamp(u + dt * ki * err, limit)\n    return u1, -(f_d + kf * err + u1) - dn * vn",
     "clamp(u + dt * ki * err, limit)\n    return u1, -(f_d + kf * err + u1) + dn * vn",
     "hybrid: normal damping sign"),
    (f"{CONTROLLERS}/force_tracking.py",
     "clamp(u + dt * ki * err, limit)\n    return u1, select * (kf * err + u1)",
     "clamp(u + dt * ki * err, limit)\n    return u1, select * (kf * err - u1)",
     "force tracking: integral shift subtracted"),
    (f"{CONTROLLERS}/force_tracking.py", "u, delta = shift(g[3 * stride + l], g[4 * stride + l]",
     "u, delta = shift(g[4 * stride + l], g[3 * stride + l]",
     "force tracking: kf and ki swapped"),
    # --- the sensor
    (KERNEL, "w[(DYN + 1) * LANES + l]) + ep[1]", "w[(DYN + 1) * LANES + l]) + ep[0]",
     "sensor: y position noise reads the x column"),
    (KERNEL, "w[(VEL + 2) * LANES + l]) + ev[2]", "w[(VEL + 2) * LANES + l])",
     "sensor: no velocity noise on z"),
    (KERNEL, "w[(MF + r) * LANES + l] = pick(late, w[(DF + r) * LANES + l], now) + noise[r]",
     "w[(MF + r) * LANES + l] = now + noise[r]", "sensor: force delay ignored"),
]  # fmt: skip

DEFAULT_SUITES = {
    "default": "tests/test_kernel_vs_reference.py tests/test_objective.py tests/test_one_dof.py "
    "tests/test_simulation.py tests/test_closed_form.py",
}
PYTEST = ["-x", "-q", "-n", "0", "-p", "no:cacheprovider",
          "-k", "not regenerated and not generator"]  # fmt: skip


def check_table(root: Path, mutants=MUTANTS) -> list[str]:
    """Problems with the table against the source under ``root`` (empty: all entries apply)."""
    problems = []
    for k, (file, old, _new, what) in enumerate(mutants):
        text = (root / file).read_text()
        count = text.count(old)
        if count != 1:
            problems.append(f"mutant {k} ({what}): old text found {count} times in {file}")
    return problems


def copy_tree(dest: Path) -> None:
    for part in ("src", "tests", "tools", "examples"):
        shutil.copytree(
            ROOT / part, dest / part, ignore=shutil.ignore_patterns("__pycache__", "*.nb[ic]")
        )
    shutil.copy(ROOT / "pyproject.toml", dest / "pyproject.toml")


def tests_from_revision(rev: str, files: list[str], dest: Path) -> list[str]:
    """Check out ``files`` (and the helpers beside them) as of ``rev`` into ``dest``."""
    out = dest / f"tests_{rev}"
    (out / "tests").mkdir(parents=True, exist_ok=True)
    listing = subprocess.run(
        ["git", "ls-tree", "--name-only", rev, "tests/"], cwd=ROOT, check=True,
        capture_output=True, text=True,
    ).stdout.split()  # fmt: skip
    for path in listing:
        data = subprocess.run(
            ["git", "show", f"{rev}:{path}"], cwd=ROOT, check=True, capture_output=True
        ).stdout
        (out / path).write_bytes(data)
    return [str(out / f) for f in files]


def drop_kernel_cache(cache: Path, file: str) -> None:
    stem = Path(file).stem
    for p in cache.rglob(f"{stem}.*.nb[ic]"):
        p.unlink()


def run_suite(tree: Path, cache: Path, files: list[str], timeout: float) -> tuple[str, float]:
    env = dict(os.environ, PYTHONPATH=str(tree / "src"), NUMBA_CACHE_DIR=str(cache))
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(
            [sys.executable, "-m", "pytest", "-c", str(tree / "pyproject.toml"),
             "--rootdir", str(tree), *PYTEST, *files], cwd=tree, env=env,
            capture_output=True, text=True, timeout=timeout,
        )  # fmt: skip
    except subprocess.TimeoutExpired:
        return "killed (timeout)", time.perf_counter() - t0
    dt = time.perf_counter() - t0
    if proc.returncode == 0:
        return "survived", dt
    if proc.returncode == 1:
        return "killed", dt
    return f"error (pytest exit {proc.returncode}): {proc.stdout[-300:]}", dt


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--list", action="store_true", help="print the table and check it")
    ap.add_argument("--only", type=int, nargs="*", help="mutant numbers to run")
    ap.add_argument("--suite", action="append", default=[], metavar="NAME[@REV]=FILES")
    ap.add_argument("--timeout", type=float, default=600.0, help="per suite run [s]")
    ap.add_argument("--json", type=Path, help="write the results here")
    args = ap.parse_args(argv)

    chosen = range(len(MUTANTS)) if args.only is None else args.only
    # a run checks the entries it applies (--list all of them)
    problems = check_table(ROOT, MUTANTS if args.list else [MUTANTS[k] for k in chosen])
    if args.list:
        for k, (file, _old, _new, what) in enumerate(MUTANTS):
            print(f"{k:3d}  {file}  {what}")
    if problems:
        print("stale mutant table:\n  " + "\n  ".join(problems), file=sys.stderr)
        return 2
    if args.list:
        return 0
    specs = args.suite or [f"{k}={v}" for k, v in DEFAULT_SUITES.items()]

    with tempfile.TemporaryDirectory(prefix="imptune-mutants-") as tmp:
        tmp = Path(tmp)
        tree, cache = tmp / "tree", tmp / "numba-cache"
        copy_tree(tree)
        suites: dict[str, list[str]] = {}
        for spec in specs:
            name, _, files = spec.partition("=")
            name, _, rev = name.partition("@")
            paths = files.split()
            suites[name] = tests_from_revision(rev, paths, tmp) if rev else paths
        # the unmutated tree must pass every suite, or a "kill" means nothing
        print("baseline (unmutated) ...", flush=True)
        for name, files in suites.items():
            outcome, dt = run_suite(tree, cache, files, args.timeout)
            print(f"  {name}: {outcome} ({dt:.0f} s)", flush=True)
            if outcome != "survived":
                print(f"suite {name!r} fails without mutation: fix it first", file=sys.stderr)
                return 2
        results = []
        for k in chosen:
            file, old, new, what = MUTANTS[k]
            target = tree / file
            original = target.read_text()
            try:
                target.write_text(original.replace(old, new, 1))
                drop_kernel_cache(cache, file)
                row = {"mutant": k, "file": file, "description": what}
                for name, files in suites.items():
                    outcome, dt = run_suite(tree, cache, files, args.timeout)
                    row[name] = outcome
                    row[f"{name}_s"] = round(dt, 1)
                results.append(row)
                print(f"{k:3d} {what:58s} "
                      + "  ".join(f"{n}: {row[n]}" for n in suites), flush=True)  # fmt: skip
            finally:
                target.write_text(original)
                drop_kernel_cache(cache, file)
    print()
    for name in suites:
        killed = [r for r in results if r[name].startswith("killed")]
        survived = [r for r in results if r[name] == "survived"]
        print(f"suite {name}: {len(killed)} of {len(results)} killed "
              f"({100.0 * len(killed) / max(len(results), 1):.0f} %)")  # fmt: skip
        for r in survived:
            print(f"  survived: {r['mutant']} {r['description']}")
        for r in results:
            if not (r[name].startswith("killed") or r[name] == "survived"):
                print(f"  {r['mutant']}: {r[name]}")
    if args.json:
        args.json.write_text(json.dumps({"suites": suites, "results": results}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
