"""The control laws a scenario can choose (``controller.law``), one module each.

Each module holds its law's step written once on scalars, ``control``: the
kernel (:mod:`imptune.sim.kernel`) inlines it, compiled for that law alone;
the NumPy reference (:mod:`imptune.sim.reference`) and the MuJoCo loop
(:mod:`imptune.bridges.mujoco_run`) run the same code as plain Python
(:func:`imptune.infra.numba_setup.python_twin`). Beside it: ``step_inputs``
(what the step reads of the plan at a step), its gain layouts, defaults,
state rows, whether it reads the force sensor and which error its integral
acts on. This registry maps the
law's name to the integer the kernel is specialised on and to that module; a
new law is one module plus one line below (docs/controllers.md, "A law's
step", says what each name means).
"""

from __future__ import annotations

from dataclasses import dataclass
from types import ModuleType

import numpy as np

from imptune.controllers import admittance, force_tracking, hybrid, impedance
from imptune.controllers import variable_impedance as variable
from imptune.controllers.gains import GainLayout, describe, to_axes, to_rows
from imptune.infra.numba_setup import python_twin

# imptune: kernel constants (the law ids and STATE_ROWS below are compiled into the kernel)
#: the kernel's compile-time law ids
IMPEDANCE, VARIABLE_IMPEDANCE, ADMITTANCE, HYBRID, FORCE_TRACKING = 0, 1, 2, 3, 4
#: workspace rows every lane keeps for a law's own state (the most any law needs)
STATE_ROWS = 2


@dataclass(frozen=True)
class Law:
    name: str
    id: int
    module: ModuleType

    def layouts(self, n_segments: int) -> tuple[GainLayout, ...]:
        """The gain layouts the law accepts, the tuned one first."""
        layouts = getattr(self.module, "layouts", None)
        return layouts(n_segments) if callable(layouts) else self.module.LAYOUTS

    def tuned(self, n_segments: int) -> GainLayout:
        return self.layouts(n_segments)[0]

    def default_gains(self, n_segments: int) -> list[float]:
        return self._per_segment(self.module.DEFAULT_GAINS, n_segments)

    def default_bounds(self, n_segments: int) -> tuple[list[float], list[float]]:
        """``tuning.p_min, p_max`` when the file gives none."""
        m = self.module
        return (
            self._per_segment(m.DEFAULT_P_MIN, n_segments),
            self._per_segment(m.DEFAULT_P_MAX, n_segments),
        )

    def _per_segment(self, values: tuple[float, ...], n_segments: int) -> list[float]:
        per_segment = getattr(self.module, "GAINS_PER_SEGMENT", False)
        return list(values) * (n_segments if per_segment else 1)

    @property
    def reads_force(self) -> bool:
        return bool(self.module.READS_FORCE)

    @property
    def state_rows(self) -> int:
        """How many of the :data:`STATE_ROWS` rows the law keeps its state in."""
        return int(self.module.STATE)

    @property
    def integrates_reference_error(self) -> bool:
        """Whether the integral acts on the reference error (else the task path's)."""
        return bool(self.module.INTEGRATES_REFERENCE_ERROR)

    def plan(self, scenario, path, contact: np.ndarray) -> dict:
        """The per-step arrays of ``ControllerData`` the law's step reads: the module's
        ``plan(scenario, path, contact)`` over the defaults (no schedule, the contact
        steps selected, no clamp)."""
        S = path.t.shape[0]
        arrays = dict(
            blend_from=np.zeros(S, dtype=np.int64),
            blend_to=np.zeros(S, dtype=np.int64),
            blend=np.ones(S),
            selection=np.ascontiguousarray(contact, dtype=float),
            force_limit=0.0,
        )
        planner = getattr(self.module, "plan", None)
        if planner is not None:
            arrays.update(planner(scenario, path, contact))
        return arrays

    def step(self, gains, state, integral, xd, vd, ff, vt, normal, f_d, p, v, f_m, inputs):
        """The law's compiled step run as Python on one gain vector (stride 1, lane 0):
        ``(e, F, state)`` as (3,), (3,) and (STATE_ROWS,) arrays."""
        w = np.zeros(9 + STATE_ROWS)  # rows E, FI, INTEG (3 each), then the state's
        w[6:9] = integral
        w[9:] = state
        python_twin(self.module.control)(
            np.asarray(gains, dtype=float), w, 1, 0, (0, 3, 6, 9), tuple(xd), tuple(vd),
            tuple(ff), vt, tuple(normal), f_d, tuple(p), tuple(v), f_m, inputs,
        )  # fmt: skip
        return w[0:3].copy(), w[3:6].copy(), w[9:].copy()

    def step_inputs(self, controller, s: int, dt: float):
        """What the law's step reads of the plan's ``ControllerData`` at step ``s``."""
        return python_twin(self.module.step_inputs)(controller, s, dt)


LAWS = {
    impedance.NAME: Law(impedance.NAME, IMPEDANCE, impedance),
    variable.NAME: Law(variable.NAME, VARIABLE_IMPEDANCE, variable),
    admittance.NAME: Law(admittance.NAME, ADMITTANCE, admittance),
    hybrid.NAME: Law(hybrid.NAME, HYBRID, hybrid),
    force_tracking.NAME: Law(force_tracking.NAME, FORCE_TRACKING, force_tracking),
}
#: the built-in laws' names (names() includes those registered later)
NAMES = tuple(LAWS)
BY_ID = {law.id: law for law in LAWS.values()}

#: what a law's module must define (docs/controllers.md, "Where it lives")
REQUIRED = ("NAME", "DEFAULT_GAINS", "DEFAULT_P_MIN", "DEFAULT_P_MAX", "STATE", "READS_FORCE",
            "INTEGRATES_REFERENCE_ERROR", "step_inputs", "control")  # fmt: skip
#: the first kernel id of a law registered at run time
PLUGIN_IDS = 1000


def register(module: ModuleType) -> Law:
    """Add the control law ``module`` defines (a law outside this package) to the registry.

    Its kernel id is drawn from a hash of the module's source, so a changed law
    compiles a kernel of its own instead of loading the old one from the cache
    (the cache's name hashes this package's sources only). A ValueError names
    what is missing or taken.
    """
    import inspect
    import zlib

    missing = [a for a in REQUIRED if not hasattr(module, a)]
    if not hasattr(module, "LAYOUTS") and not callable(getattr(module, "layouts", None)):
        missing.append("LAYOUTS")
    if missing:
        raise ValueError(f"{module.__name__}: a control law module needs {', '.join(missing)}")
    if module.NAME in LAWS:
        raise ValueError(f"{module.__name__}: controller.law {module.NAME!r} is taken")
    if not 0 <= int(module.STATE) <= STATE_ROWS:
        raise ValueError(f"{module.__name__}: STATE must be 0 to {STATE_ROWS}")
    source = inspect.getsource(module).encode()
    entry = Law(module.NAME, PLUGIN_IDS + zlib.crc32(source) % 1_000_000_000, module)
    if entry.id in BY_ID:
        raise ValueError(f"{module.__name__}: the same source as law {BY_ID[entry.id].name!r}")
    LAWS[entry.name] = entry
    BY_ID[entry.id] = entry
    return entry


def names() -> tuple[str, ...]:
    """The laws' names, the registered ones included."""
    return tuple(LAWS)


def law(name: str) -> Law:
    """The law called ``name``; a ValueError naming ``controller.law`` and the choices."""
    try:
        return LAWS[name]
    except (KeyError, TypeError):
        allowed = ", ".join(repr(n) for n in LAWS)
        raise ValueError(f"controller.law: unknown law {name!r}; allowed: {allowed}") from None


def check_count(name: str, count: int, n_segments: int, field: str) -> None:
    """A ValueError naming ``field`` when ``count`` values fit none of the law's layouts."""
    layouts = law(name).layouts(n_segments)
    if all(lay.count != count for lay in layouts):
        raise ValueError(
            f"{field}: controller.law = {name!r} takes {describe(layouts)}, got {count}"
        )


def kernel_rows(name: str, gains: object, n_segments: int, field: str = "gains") -> np.ndarray:
    """Gains (one vector or rows) of law ``name`` -> the (N, count) rows its kernel reads."""
    if name == impedance.NAME:
        return to_axes(gains, field)  # (N, 9), with the messages it always gave
    return to_rows(gains, law(name).layouts(n_segments), field, name)
