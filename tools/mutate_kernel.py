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
``NUMBA_CACHE_DIR``; the kernel's cache files are deleted before every mutant
so that Numba compiles the mutated source (its cache checks only timestamps).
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

# (file, exact old text, new text, description); the old text must be unique in the file
MUTANTS: list[tuple[str, str, str, str]] = [
    # --- shared helpers (both paths)
    (KERNEL, "depth = (force / k) ** (1.0 / expo)", "depth = (force / k) ** expo",
     "virtual trajectory: Hunt-Crossley depth exponent inverted"),
    (KERNEL, "return depth + (force / kn if kn > 0.0 else 0.0)",
     "return depth - (force / kn if kn > 0.0 else 0.0)",
     "virtual trajectory: controller deflection subtracted"),
    (KERNEL, "scale = -mu * fn / math.sqrt(", "scale = mu * fn / math.sqrt(",
     "friction pushes along the sliding velocity"),
    (KERNEL, "depth = plane_offset - (n[0] * p[0] + n[1] * p[1] + n[2] * p[2])",
     "depth = plane_offset - (n[0] * p[0] + n[1] * p[1] + n[2] * p[1])",
     "generic contact: depth reads p[1] for p[2]"),
    # --- generic path (_rollout)
    (KERNEL, "kn = gains[0] * nx * nx + gains[1] * ny * ny + gains[2] * nz * nz",
     "kn = gains[0] * nx * nx + gains[1] * ny * ny + gains[1] * nz * nz",
     "generic: normal stiffness takes ky for kz"),
    (KERNEL, "xr = x_d[s, r] - off * normal[r]", "xr = x_d[s, r] + off * normal[r]",
     "generic: virtual trajectory aims above the surface"),
    (KERNEL, "gains[3 + r] * (xd_d[s, r] - v[r])", "gains[3 + r] * (xd_d[s, r] + v[r])",
     "generic: damping sign"),
    (KERNEL, "+ gains[6 + r] * integ[r] + f_ff[s, r])", "+ gains[6 + r] * integ[r] - f_ff[s, r])",
     "generic: force feed-forward sign"),
    (KERNEL, "gravity, qd, qdd_d[s], 1.0, tau, work)",
     "gravity, qd, qdd_d[s - 1], 1.0, tau, work)", "generic: measured feed-forward one step late"),
    (KERNEL, "gravity, zero, zero, 1.0, tau, work)", "gravity, qd, zero, 1.0, tau, work)",
     "generic: gravity feed-forward includes Coriolis"),
    (KERNEL, "tau[i] = min(max(t, -lim), lim)", "tau[i] = max(t, -lim)",
     "generic: upper torque limit dropped"),
    (KERNEL, "objective += w_pos[s] * pos_err2 + w_force[s] * ferr * ferr\n        if record:\n"
     "            for i in range(n):",
     "objective += w_force[s] * pos_err2 + w_pos[s] * ferr * ferr\n        if record:\n"
     "            for i in range(n):",
     "generic: eq. 17 weights swapped"),
    (KERNEL, "+ fn * (J[0, i] * normal[0] + J[1, i] * normal[1]",
     "- fn * (J[0, i] * normal[0] + J[1, i] * normal[1]",
     "generic: plate force pulls"),
    (KERNEL, "qd[i] += dt * qdd[i]\n                q[i] += dt * qd[i]",
     "q[i] += dt * qd[i]\n                qd[i] += dt * qdd[i]",
     "generic: explicit instead of semi-implicit Euler"),
    (KERNEL, "a = 0.5 * dt if stage < 3 else dt", "a = 0.5 * dt if stage < 2 else dt",
     "generic RK4: third stage at the full step"),
    (KERNEL, "integ[r] += dt * dx[r]", "integ[r] += dt * e[r]",
     "generic: integral on the virtual-trajectory error"),
    (KERNEL, "elif abs(qd[i]) > max_speed:", "elif i < n - 1 and abs(qd[i]) > max_speed:",
     "generic: speed check skips the last joint"),
    (KERNEL, "rec_xr[s, r] = e[r] + p[r]", "rec_xr[s, r] = e[r] + x_d[s, r]",
     "generic: recorded reference off"),
    (KERNEL, "# diverging later is better than diverging sooner, and both worse than any run\n"
     "        objective = penalty * (2.0 - steps / S)",
     "# diverging later is better than diverging sooner, and both worse than any run\n"
     "        objective = penalty * (2.0 - (steps - 1) / S)",
     "generic: divergence penalty counts one step less"),
    # --- closed-form path (_rollout_rrr)
    (KERNEL, "kn = kx * nx * nx + ky * ny * ny + kz * nz * nz",
     "kn = kx * nx * nx + ky * ny * ny + kx * nz * nz", "rrr: normal stiffness takes kx for kz"),
    (KERNEL, "e2 = (x_d[s, 2] - off * nz) - p2", "e2 = (x_d[s, 2] + off * nz) - p2",
     "rrr: virtual trajectory aims above the surface"),
    (KERNEL, "F1 = ky * e1 + by * (xd_d[s, 1] - v1) + iy * int1 + f_ff[s, 1]",
     "F1 = ky * e1 + by * (xd_d[s, 1] - v1) + iy * int0 + f_ff[s, 1]",
     "rrr: y integral reads the x integral"),
    (KERNEL, "pos_err2 = dx0 * dx0 + dx1 * dx1 + dx2 * dx2",
     "pos_err2 = dx0 * dx0 + dx1 * dx1 + dx1 * dx1", "rrr: position error drops z"),
    (KERNEL, "objective += w_pos[s] * pos_err2 + w_force[s] * ferr * ferr\n        if record:\n"
     "            rec_q[s, 0] = q0",
     "objective += w_force[s] * pos_err2 + w_pos[s] * ferr * ferr\n        if record:\n"
     "            rec_q[s, 0] = q0",
     "rrr: eq. 17 weights swapped"),
    (KERNEL, "u1 = (M01 * a0 + M11 * a1 + M12 * a2) + (t[19] + t[22])",
     "u1 = (M01 * a0 + M11 * a1 + M12 * a2) + (t[19] - t[22])",
     "rrr: measured feed-forward gravity sign on joint 2"),
    (KERNEL, "u0, u1, u2 = t[21], t[22], t[23]", "u0, u1, u2 = t[21], t[23], t[22]",
     "rrr: gravity feed-forward joints 2 and 3 swapped"),
    (KERNEL, "-lim2), lim2)", "-lim2), lim1)", "rrr: joint 3 clipped at joint 2's limit"),
    (KERNEL, "if abs(qd0) > max_speed or abs(qd1) > max_speed or abs(qd2) > max_speed:",
     "if abs(qd0) > max_speed or abs(qd1) > max_speed:", "rrr: speed check skips joint 3"),
    (KERNEL, "qd1 += dt / 6.0 * (kv[0, 1] + 2.0 * kv[1, 1] + 2.0 * kv[2, 1] + kv[3, 1])",
     "qd1 += dt / 6.0 * (kv[0, 1] + 2.0 * kv[1, 1] + 2.0 * kv[1, 1] + kv[3, 1])",
     "rrr RK4: joint 2 velocity uses stage 2 twice"),
    (KERNEL, "int2 += dt * dx2", "int2 += dt * e2",
     "rrr: z integral on the virtual-trajectory error"),
    (KERNEL, "contact_c, contact_exp, ts[0], ts[1], ts[2],",
     "contact_c, contact_exp, p0, p1, p2,", "rrr RK4: stage contact at the step's start point"),
    (KERNEL, "b0 = tau0 - (c0 + g0) + fn", "b0 = tau0 - (c0 - g0) + fn",
     "rrr: gravity sign on joint 1's acceleration"),
    (KERNEL, "rec_f_contact[s, 0] = fn * nx + ft0", "rec_f_contact[s, 0] = fn * nx",
     "rrr: recorded plate force drops x friction"),
]  # fmt: skip

DEFAULT_SUITES = {
    "default": "tests/test_kernel_vs_reference.py tests/test_objective.py tests/test_one_dof.py "
    "tests/test_simulation.py tests/test_closed_form.py",
}
PYTEST = ["-x", "-q", "-p", "no:cacheprovider", "-k", "not regenerated and not generator"]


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
    for part in ("src", "tests", "tools"):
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

    problems = check_table(ROOT)
    if args.list:
        for k, (file, _old, _new, what) in enumerate(MUTANTS):
            print(f"{k:3d}  {file}  {what}")
    if problems:
        print("stale mutant table:\n  " + "\n  ".join(problems), file=sys.stderr)
        return 2
    if args.list:
        return 0
    specs = args.suite or [f"{k}={v}" for k, v in DEFAULT_SUITES.items()]
    chosen = range(len(MUTANTS)) if args.only is None else args.only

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
