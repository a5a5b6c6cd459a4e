"""The closed-form RRR terms as a sparse table, specialised to one robot.

Every output of :func:`imptune.robot.closed_form_rrr.terms` (end point,
Jacobian, mass matrix, Coriolis and gravity torques) is linear in the
coefficient vector ``K``: a sum of ``K[i]`` times at most two *factors*
(``1``, ``cos q0``, ``sin q0``, a harmonic ``cos/sin(b t1 + c t2)``, a speed
product ``qd_j qd_k``). :func:`monomials` reads that structure once from the
generated source; :func:`table` multiplies in the robot's ``K`` and drops the
coefficients that are exactly zero (for the paper arm 82 of 115 are), so the
compiled lockstep kernel (:mod:`imptune.sim.kernel`) loops over the nonzero
products only. The robot's numbers still come from the scenario at run time;
only its zero pattern shapes the loop.
"""

from __future__ import annotations

import ast
import inspect
from functools import lru_cache
from typing import NamedTuple

import numpy as np

from imptune.robot import closed_form_rrr as CF

#: Factors a monomial may carry, in the row order the kernel fills them.
FACTORS = (
    "one", "c0", "s0",
    "c01", "s01", "c10", "s10", "c11", "s11", "c20", "s20", "c21", "s21", "c22", "s22",
    "w00", "w01", "w02", "w11", "w12", "w22",
)  # fmt: skip
#: Outputs of ``CF.terms`` in the order it returns them.
OUTPUTS = (
    "p0", "p1", "p2", "J00", "J01", "J02", "J10", "J11", "J12", "J20", "J21", "J22",
    "M00", "M01", "M02", "M11", "M12", "M22", "c0_", "c1_", "c2_", "g0", "g1", "g2",
)  # fmt: skip


class ClosedFormTable(NamedTuple):
    """Nonzero products ``coef * F[fa] * F[fb]`` summed into dynamics row ``dest``."""

    coef: np.ndarray  # (T,) K[i] times the monomial's sign and constant
    dest: np.ndarray  # (T,) int64 row of the kernel's dynamics block (see sim.kernel)
    fa: np.ndarray  # (T,) int64 factor row
    fb: np.ndarray  # (T,) int64 factor row
    offsets: np.ndarray  # (3,) joint angle offsets (K[0:3])


Poly = dict[tuple[int | None, tuple[str, ...]], float]


def _expand(node: ast.AST) -> Poly:
    """Expand a ``+ - *`` expression of ``K[i]``, factor names and numbers into monomials."""
    if isinstance(node, ast.Name):
        return {(None, (node.id,)): 1.0}
    if isinstance(node, ast.Constant):
        return {(None, ()): float(node.value)}
    if isinstance(node, ast.Subscript):
        return {(int(ast.literal_eval(node.slice)), ()): 1.0}
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
        return {k: -v for k, v in _expand(node.operand).items()}
    if isinstance(node, ast.BinOp) and isinstance(node.op, (ast.Add, ast.Sub)):
        out = dict(_expand(node.left))
        sign = 1.0 if isinstance(node.op, ast.Add) else -1.0
        for k, v in _expand(node.right).items():
            out[k] = out.get(k, 0.0) + sign * v
        return out
    if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Mult):
        out: Poly = {}
        for (ka, fa), va in _expand(node.left).items():
            for (kb, fb), vb in _expand(node.right).items():
                if ka is not None and kb is not None:
                    raise ValueError("closed form: a product of two coefficients")
                key = (ka if ka is not None else kb, tuple(sorted(fa + fb)))
                out[key] = out.get(key, 0.0) + va * vb
        return out
    raise ValueError(f"closed form: unexpected expression {ast.dump(node)[:60]}")


@lru_cache(maxsize=1)
def monomials() -> tuple[tuple[tuple[float, int, int, int], ...], ...]:
    """Per output of ``CF.terms``: ``(sign, K index, factor a, factor b)`` monomials."""
    tree = ast.parse(inspect.getsource(CF.terms.py_func))
    exprs = {}
    for stmt in tree.body[0].body:
        if isinstance(stmt, ast.Assign) and isinstance(stmt.targets[0], ast.Name):
            exprs[stmt.targets[0].id] = stmt.value
    out = []
    for name in OUTPUTS:
        rows = []
        for (k, factors), value in _expand(exprs[name]).items():
            if value == 0.0:
                continue
            if k is None or len(factors) > 2:
                raise ValueError(f"closed form: {name} is not linear in K with <= 2 factors")
            f = [FACTORS.index(x) for x in factors] + [0, 0]
            rows.append((value, k, f[0], f[1]))
        out.append(tuple(rows))
    return tuple(out)


def table(K: np.ndarray, rows: dict[str, tuple[int, ...]]) -> ClosedFormTable:
    """The nonzero products for coefficients ``K``; output ``name`` goes to ``rows[name]``."""
    coef, dest, fa, fb = [], [], [], []
    for name, terms in zip(OUTPUTS, monomials()):
        for value, k, a, b in terms:
            c = value * K[k]
            if c == 0.0:
                continue
            for r in rows[name]:
                coef.append(c)
                dest.append(r)
                fa.append(a)
                fb.append(b)
    order = np.argsort(np.asarray(dest, dtype=np.int64), kind="stable")
    i64 = np.int64
    return ClosedFormTable(
        coef=np.ascontiguousarray(np.asarray(coef, dtype=float)[order]),
        dest=np.ascontiguousarray(np.asarray(dest, dtype=i64)[order]),
        fa=np.ascontiguousarray(np.asarray(fa, dtype=i64)[order]),
        fb=np.ascontiguousarray(np.asarray(fb, dtype=i64)[order]),
        offsets=np.ascontiguousarray(K[:3], dtype=float),
    )


def empty_table() -> ClosedFormTable:
    z = np.zeros(0, dtype=np.int64)
    return ClosedFormTable(np.zeros(0), z, z.copy(), z.copy(), np.zeros(3))
