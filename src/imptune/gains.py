"""The controller's gain vector: its layouts, names, bounds and what the kernel reads.

The paper's controller has three gains (stiffness ``k`` [N/m], damping ``b``
[N s/m], integral ``i`` [N/(m s)]), the same on every Cartesian axis; the
per-axis form has nine (``kx ky kz bx by bz ix iy iz``). Scenario files, the
CLI, calibration targets, result summaries and the optimizers' bounds all
take either; :class:`GainLayout` is the one place that knows both, and
:func:`to_axes` turns any of them into the (N, 9) rows the kernel runs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class GainLayout:
    """One way to write the gains: their names (in order) and units."""

    names: tuple[str, ...]
    units: tuple[str, ...]
    per_axis: bool

    @property
    def count(self) -> int:
        return len(self.names)

    def expand(self, rows: FloatArray) -> FloatArray:
        """(N, count) rows in this layout -> (N, 9) ``kx ky kz bx by bz ix iy iz``."""
        return rows if self.per_axis else np.repeat(rows, 3, axis=1)

    def label(self, values: object) -> str:
        """``k = 79.17 N/m, b = ...`` for reports."""
        return ", ".join(
            f"{n} = {float(v):.6g} {u}" for n, u, v in zip(self.names, self.units, values)
        )


SCALAR = GainLayout(("k", "b", "i"), ("N/m", "N s/m", "N/(m s)"), per_axis=False)
PER_AXIS = GainLayout(
    tuple(f"{g}{a}" for g in "kbi" for a in "xyz"),
    tuple(u for u in SCALAR.units for _ in range(3)),
    per_axis=True,
)
LAYOUTS = (SCALAR, PER_AXIS)
#: how the allowed forms read in a message
EXPECTED = "3 values (k, b, i) or 9 per-axis values (kx ky kz bx by bz ix iy iz)"


def layout_for(count: int, field: str = "gains") -> GainLayout:
    """The layout with ``count`` gains; a ValueError naming ``field`` for any other count."""
    for layout in LAYOUTS:
        if layout.count == count:
            return layout
    raise ValueError(f"{field}: expected {EXPECTED}, got {count}")


def to_axes(gains: object, field: str = "gains") -> FloatArray:
    """(N, 3) or (N, 9) gains (or one vector) -> (N, 9) per-axis rows, validated.

    Refuses complex, text and object arrays, non-finite and negative values,
    each with a message that names ``field``.
    """
    from imptune.errors import InputError, real_array

    try:  # complex, text and object arrays are refused, not cast
        g = np.atleast_2d(real_array(gains, field))
    except InputError:
        raise
    except (TypeError, ValueError):
        raise ValueError(f"{field}: expected numbers (k, b, i), got {gains!r}") from None
    if g.ndim != 2:
        raise ValueError(f"{field}: expected shape (N, 3) or (N, 9), got {np.shape(gains)}")
    layout = layout_for(g.shape[1], field)
    if not np.all(np.isfinite(g)):
        raise ValueError(f"{field}: must be finite")
    if np.any(g < 0):
        raise ValueError(f"{field}: must be >= 0 (k, b and i are physical gains)")
    return np.ascontiguousarray(layout.expand(g), dtype=float)
