"""A stability certificate of the sampled closed loop at the task's contact operating points.

The map differentiated is the simulation's own step,
:func:`imptune.sim.reference.reference_step` (the readable twin of the
compiled kernel: robot, controller with its integral and feed-forward mode,
contact law, integrator and time step). Its state is everything the step
carries: the joint angles and speeds and the integral of the task-path error
(only the axes with a non-zero integral gain: an unused integral is a
bookkeeping sum with eigenvalue 1 that feeds back into nothing). The control
torque is computed from that state at the start of each step and held over
it, so there is no other state.

At a few *operating points* on each contact segment (states of a simulated
run of the scenario where the end point presses with at least half the
target force, spread from the first such step to the last) the Jacobian
``A = d x_{k+1} / d x_k`` is taken by central finite differences, with a
step-size check (the same Jacobian at a quarter of the step). The compiled
kernel's step can stand in for the reference (``backend="kernel"``): the same
step to rounding and about 50 times faster per Jacobian; the constraint
metrics use it. The Jacobian's eigenvalues ``z`` give the spectral radius
``max |z|`` (the loop is locally stable when it is below 1) and, through
``s = log(z) / dt``, the natural frequency ``|s|`` and damping ratio
``-Re(s) / |s|`` of each mode.

The largest stable plate stiffness is found at each operating point with
the operating point held: the same pose, speeds and integral, the same
contact force (the plate is moved so that the new stiffness gives the old
static force at that pose), the same reference (the virtual trajectory
keeps the planned deflection), and the contact damping held fixed (N s/m
for Kelvin-Voigt, the factor of Hunt-Crossley). Only the slope of the
contact law changes. Under semi-implicit Euler the one-step Jacobian is then
exactly affine in that slope (the plate force enters the acceleration
linearly and is evaluated once, at the start of the step), so two Jacobians
give it at any stiffness; RK4 re-evaluates the plate at its stages and is
differentiated afresh at every trial stiffness. The limit is bracketed by
factors of 4 and bisected geometrically; at the point with the lowest limit
the Jacobian is then taken afresh just below and just above it as a check.
"""

from __future__ import annotations

import cmath
import dataclasses
import math
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imptune.infra.numba_setup import python_twin
from imptune.scenario.loader import as_scenario
from imptune.scenario.schema import Scenario
from imptune.sim import kernel as Kn
from imptune.sim import laws
from imptune.sim.metrics import STABILITY_METRICS
from imptune.sim.plan import Prepared, gains_to_axes, prepare
from imptune.sim.reference import reference_step
from imptune.sim.result import SimulationResult

FloatArray = NDArray[np.float64]

__all__ = [
    "Mode",
    "OperatingPoint",
    "PointCertificate",
    "StabilityCertificate",
    "one_step_jacobian",
    "operating_points",
    "stability",
    "stability_metrics",
]

#: |z| within this of 1 counts as neutrally stable (a direction without stiffness)
NEUTRAL_TOL = 1e-7
#: relative width at which the bisection on the plate stiffness stops
STIFFNESS_RTOL = 1e-3
#: the search for a limit gives up this many times above the plate's stiffness
STIFFNESS_SPAN = 1e9
#: finite-difference steps: joint angle [rad], joint speed [rad/s], integral [m s]
FD_STEP = (2e-6, 2e-6, 1e-6)
#: the angle step moves the end point at most this fraction of the plate depth
FD_DEPTH_FRACTION = 1e-3


@dataclass(frozen=True)
class OperatingPoint:
    """A state of the closed loop at step ``step`` of the task (from a simulated run)."""

    step: int
    t: float  # [s]
    segment: int  # index of the task segment
    q: FloatArray  # (n,) [rad]
    qd: FloatArray  # (n,) [rad/s]
    integral: FloatArray  # (3,) integral of x_d - p [m s]
    normal_force: float  # [N]


@dataclass(frozen=True)
class Mode:
    """One eigenvalue ``z`` of the one-step map and its continuous-time reading."""

    z: complex
    wn: float  # natural frequency |s| [rad/s], s = log(z) / dt
    zeta: float  # damping ratio -Re(s) / |s| (negative: growing)

    @property
    def magnitude(self) -> float:
        return abs(self.z)

    def to_dict(self) -> dict[str, float]:
        return {
            "z_real": self.z.real,
            "z_imag": self.z.imag,
            "abs_z": abs(self.z),
            "natural_frequency_rad_s": self.wn,
            "damping_ratio": self.zeta,
        }


def modes_of(eigenvalues: Iterable[complex], dt: float) -> list[Mode]:
    """Modes of discrete eigenvalues, one per conjugate pair (Im z >= 0), slowest first.

    ``z = 0`` (a mode the step removes entirely) reads as ``wn = inf``.
    """
    out = []
    for z in eigenvalues:
        z = complex(z)
        if z.imag < -1e-12 * max(1.0, abs(z)):
            continue  # its conjugate stands for the pair
        if z == 0:
            out.append(Mode(z, math.inf, 1.0))
            continue
        s = cmath.log(z) / dt
        wn = abs(s)
        out.append(Mode(z, wn, -s.real / wn if wn > 0 else 0.0))
    return sorted(out, key=lambda m: m.wn)


@dataclass(frozen=True)
class PointCertificate:
    """The linearisation at one operating point."""

    point: OperatingPoint
    spectral_radius: float
    modes: list[Mode]  # slowest first
    fd_change: float  # max |A_h - A_{h/4}| (the step-size check)
    max_stable_stiffness: float  # [N/m or the plate law's unit]; inf if none found
    limit_check: tuple[float, float] | None  # direct spectral radius just below / above
    smooth: bool  # the stencil stayed on one side of every kink (contact, torque limit)

    @property
    def slowest(self) -> Mode:
        return self.modes[0]

    @property
    def fastest(self) -> Mode:
        return self.modes[-1]

    @property
    def dominant(self) -> Mode:
        """The mode of largest |z|: the one that decays slowest per step."""
        return max(self.modes, key=lambda m: m.magnitude)

    def to_dict(self) -> dict[str, Any]:
        p = self.point
        return {
            "step": p.step,
            "t_s": p.t,
            "segment": p.segment,
            "normal_force_n": p.normal_force,
            "spectral_radius": self.spectral_radius,
            "slowest_mode": self.slowest.to_dict(),
            "fastest_mode": self.fastest.to_dict(),
            "dominant_mode": self.dominant.to_dict(),
            "modes": [m.to_dict() for m in self.modes],
            "fd_change": self.fd_change,
            "max_stable_plate_stiffness": self.max_stable_stiffness,
            "limit_check_spectral_radius": None
            if self.limit_check is None
            else list(self.limit_check),
            "smooth": self.smooth,
        }


@dataclass(frozen=True)
class StabilityCertificate:
    """Local stability of the sampled loop at the task's contact operating points.

    ``spectral_radius`` and ``max_stable_plate_stiffness`` are the worst over
    the points; ``stability_margin = 1 - spectral_radius`` and
    ``stable_stiffness_ratio = max_stable_plate_stiffness / plate stiffness``
    are the metrics a constraint may limit (see :data:`STABILITY_METRICS`).
    """

    scenario: str
    gains: FloatArray  # (9,)
    dt: float
    integrator: str
    plate_model: str
    plate_stiffness: float
    plate_damping: float
    points: list[PointCertificate]
    state: list[str]  # names of the state variables, in the Jacobian's order
    elapsed_s: float
    notes: list[str] = field(default_factory=list)

    @property
    def spectral_radius(self) -> float:
        return max((p.spectral_radius for p in self.points), default=math.nan)

    @property
    def stable(self) -> bool:
        return bool(self.points) and self.spectral_radius <= 1.0 + NEUTRAL_TOL

    @property
    def stability_margin(self) -> float:
        return 1.0 - self.spectral_radius

    @property
    def max_stable_plate_stiffness(self) -> float:
        return min((p.max_stable_stiffness for p in self.points), default=math.nan)

    @property
    def stable_stiffness_ratio(self) -> float:
        return self.max_stable_plate_stiffness / self.plate_stiffness

    @property
    def metrics(self) -> dict[str, float]:
        return {
            "stability_margin": self.stability_margin,
            "stable_stiffness_ratio": self.stable_stiffness_ratio,
        }

    def to_dict(self) -> dict[str, Any]:
        return {
            "scenario": self.scenario,
            "gains": self.gains.tolist(),
            "dt_s": self.dt,
            "integrator": self.integrator,
            "plate": {
                "model": self.plate_model,
                "stiffness": self.plate_stiffness,
                "damping": self.plate_damping,
                "damping_in_sweep": "held fixed",
            },
            "stable": self.stable,
            "spectral_radius": self.spectral_radius,
            "stability_margin": self.stability_margin,
            "max_stable_plate_stiffness": self.max_stable_plate_stiffness,
            "stable_stiffness_ratio": self.stable_stiffness_ratio,
            "state": self.state,
            "points": [p.to_dict() for p in self.points],
            "method": "central finite differences of imptune.sim.reference.reference_step",
            "elapsed_s": self.elapsed_s,
            "notes": self.notes,
        }

    def table(self) -> str:
        """The certificate as a text table, one row per operating point."""
        lines = [
            f"scenario {self.scenario}: dt = {self.dt:g} s, {self.integrator}, "
            f"{self.plate_model} plate k = {self.plate_stiffness:.6g}, "
            f"c = {self.plate_damping:.6g} (held fixed in the stiffness search)",
            f"state: {', '.join(self.state)}",
            "",
            f"{'t [s]':>8} {'f_n [N]':>8} {'rho':>10} | {'dominant':>9} {'zeta':>6} | "
            f"{'slowest':>9} {'zeta':>6} | {'fastest':>9} {'zeta':>6} | {'k_max':>10}",
            f"{'':>8} {'':>8} {'max |z|':>10} | {'wn [rad/s]':>16} | {'wn [rad/s]':>16} | "
            f"{'wn [rad/s]':>16} | {'[N/m]':>10}",
        ]
        for p in self.points:
            d, s, f = p.dominant, p.slowest, p.fastest
            lines.append(
                f"{p.point.t:8.3f} {p.point.normal_force:8.2f} {p.spectral_radius:10.7f} | "
                f"{d.wn:9.4g} {d.zeta:6.3f} | {s.wn:9.4g} {s.zeta:6.3f} | "
                f"{f.wn:9.4g} {f.zeta:6.3f} | {p.max_stable_stiffness:10.4g}"
            )
        verdict = "stable" if self.stable else "UNSTABLE"
        if not self.points:
            verdict = "no certificate: no contact operating point"
        lines += [
            "",
            f"spectral radius {self.spectral_radius:.7f} ({verdict}; "
            f"stability_margin = {self.stability_margin:.3g})",
            f"largest stable plate stiffness {self.max_stable_plate_stiffness:.4g} "
            f"= {self.stable_stiffness_ratio:.4g} x the plate's (stable_stiffness_ratio)",
        ]
        lines += [f"note: {n}" for n in self.notes]
        return "\n".join(lines)


# -- operating points ---------------------------------------------------------------------
def integral_series(result: SimulationResult) -> FloatArray:
    """The controller's integral state at the start of each recorded step, (S, 3) [m s].

    The kernel adds ``dt (x_d - p)`` after each step; the run records ``x_d``
    and ``p``, so the sum is rebuilt in the same order.
    """
    dt = result.scenario.simulation.dt
    steps = dt * (result.x_desired - result.x)
    return np.vstack([np.zeros((1, 3)), np.cumsum(steps, axis=0)[:-1]])


def operating_points(
    prepared: Prepared, result: SimulationResult, per_segment: int = 5
) -> list[OperatingPoint]:
    """``per_segment`` states on each contact segment where the end point presses.

    A state presses when its plate force is at least half the segment's
    target (any force for a target of 0). The points are spread evenly over
    those steps, the first and the last included (for 1: the middle one):
    the arm's apparent mass, and with it the stiffness limit, changes along
    the segment and is often smallest at an end of it.
    """
    segs = prepared.scenario.task.segments
    segment = prepared.path.segment[: result.steps]
    integral = integral_series(result)
    points = []
    for j, seg in enumerate(segs):
        if not seg.contact:
            continue
        floor = 0.5 * seg.force if seg.force > 0 else 0.0
        f = result.normal_force
        pressing = np.flatnonzero((segment == j) & (f > 0.0) & (f >= floor))
        if pressing.size == 0:
            continue
        if per_segment == 1:
            picks = [pressing[pressing.size // 2]]
        else:
            picks = pressing[np.round(np.linspace(0, pressing.size - 1, per_segment)).astype(int)]
        for s in dict.fromkeys(int(k) for k in picks):
            points.append(
                OperatingPoint(
                    step=s,
                    t=float(result.t[s]),
                    segment=j,
                    q=result.q[s].copy(),
                    qd=result.qd[s].copy(),
                    integral=integral[s].copy(),
                    normal_force=float(f[s]),
                )
            )
    return points


# -- the one-step map and its Jacobian -------------------------------------------------------
def _kernel_step(prepared: Prepared, gains: FloatArray, s: int) -> Callable:
    """Step ``s`` by the compiled kernel, from any state: ``(q, qd, integral) -> next``.

    The kernel starts every run at rest integral-free from ``run.q0, qd0``: a
    plan of the two steps ``s, s+1`` starting at the given ``q, qd`` and with
    ``Ki * integral`` added to the force feed-forward (where eq. 16 adds it
    too) is that step; the recording's second row is the state after it.
    About 50 times faster than the reference; the same step to rounding.
    """
    plan = prepared.plan
    task, obj = plan.task, plan.objective
    n = prepared.robot.n_joints
    plan = plan._replace(sensor=Kn.ideal_sensor())  # see stability(): the noise-free loop
    rows = slice(s, s + 2) if s + 1 < task.x_d.shape[0] else slice(s, s + 1)

    def cut(a: FloatArray) -> FloatArray:
        return np.ascontiguousarray(a[rows])

    short = task._replace(**{k: cut(getattr(task, k)) for k in task._fields})
    objective = obj._replace(w_pos=cut(obj.w_pos), w_force=cut(obj.w_force))
    ki, dt, x_d = gains[6:9], plan.run.dt, task.x_d[s]
    steps = short.x_d.shape[0]

    def step(q: FloatArray, qd: FloatArray, integral: FloatArray) -> tuple:
        f_ff = short.f_ff.copy()
        f_ff[0] += ki * integral
        one = plan._replace(
            task=short._replace(f_ff=f_ff),
            objective=objective,
            run=plan.run._replace(q0=np.array(q, dtype=float), qd0=np.array(qd, dtype=float)),
        )
        rec = Kn.empty_recording(n, steps)
        g = gains.copy()
        g[6:9] = 0.0  # the integral acts through f_ff above
        _, _, done = Kn.run_block(one, g[None, :], rec)
        if steps == 2 and done[0] == 2:
            q1, qd1 = rec.q[1].copy(), rec.qd[1].copy()
        else:  # the task's last step, or one that tripped a limit: nothing recorded the
            # state after it; the reference computes it
            st = reference_step(prepared, gains, s, q, qd, integral)
            q1, qd1 = st.q, st.qd
        p = rec.x[0]
        fn = float(rec.f_normal[0])
        return q1, qd1, integral + dt * (x_d - p), fn, rec.tau[0].copy()

    return step


def _state_map(
    prepared: Prepared,
    gains: FloatArray,
    point: OperatingPoint,
    axes: Sequence[int],
    backend: str = "reference",
) -> tuple[Callable[[FloatArray], tuple[FloatArray, tuple]], FloatArray]:
    """``x -> (x_next, kinks)`` of step ``point.step`` and the point's state ``x``.

    ``backend`` is ``"reference"`` (:func:`imptune.sim.reference.reference_step`)
    or ``"kernel"`` (the compiled step, :func:`_kernel_step`). ``kinks`` says on
    which side of each kink of the step the state lies (in contact or not,
    which torques are clipped): a finite difference across one is not a
    derivative.
    """
    n = point.q.shape[0]
    base = point.integral.copy()
    limit = prepared.plan.controller.torque_limit
    kernel_step = _kernel_step(prepared, gains, point.step) if backend == "kernel" else None

    def fun(x: FloatArray) -> tuple[FloatArray, tuple]:
        integral = base.copy()
        integral[list(axes)] = x[2 * n :]
        if kernel_step is None:
            st = reference_step(prepared, gains, point.step, x[:n], x[n : 2 * n], integral)
            q1, qd1, integral1, fn, tau = st.q, st.qd, st.integral, st.fn, st.tau
        else:
            q1, qd1, integral1, fn, tau = kernel_step(x[:n], x[n : 2 * n], integral)
        nxt = np.concatenate([q1, qd1, integral1[list(axes)]])
        return nxt, (fn > 0.0, tuple(np.abs(tau) >= limit))

    x0 = np.concatenate([point.q, point.qd, base[list(axes)]])
    return fun, x0


def _steps(prepared: Prepared, point: OperatingPoint, n: int, n_int: int) -> FloatArray:
    """Finite-difference step of each state variable (see :data:`FD_STEP`)."""
    hq, hqd, hi = FD_STEP
    surface = prepared.plan.surface
    depth = _depth(prepared, point)
    if depth > 0:
        # |dp| <= |J|_2 |dq|: the largest end-point motion per radian at this pose
        reach = max(1e-3, float(np.linalg.norm(prepared.robot.jacobian(point.q), 2)))
        hq = min(hq, FD_DEPTH_FRACTION * depth / reach)
        # speed steps change the contact rate by J dqd; keep the force change small too
        if surface.damping > 0 and surface.model == Kn.KELVIN_VOIGT:
            hqd = min(hqd, 1e-4 * max(point.normal_force, 1.0) / (surface.damping * reach))
    return np.concatenate([np.full(n, hq), np.full(n, hqd), np.full(n_int, hi)])


def _end_point(prepared: Prepared, q: FloatArray) -> FloatArray:
    return prepared.robot.fk(q)


def _depth(prepared: Prepared, point: OperatingPoint) -> float:
    s = prepared.plan.surface
    return float(s.offset - s.normal @ _end_point(prepared, point.q))


def one_step_jacobian(
    fun: Callable[[FloatArray], tuple[FloatArray, tuple]], x0: FloatArray, h: FloatArray
) -> tuple[FloatArray, bool]:
    """Central-difference Jacobian of ``fun`` at ``x0`` with steps ``h``, and smoothness.

    Returns ``(A, smooth)``; ``smooth`` is False when a stencil point lies on
    the other side of a kink than ``x0``.
    """
    _, kinks0 = fun(x0)
    A = np.empty((x0.size, x0.size))
    smooth = True
    for i in range(x0.size):
        e = np.zeros_like(x0)
        e[i] = h[i]
        fp, kp = fun(x0 + e)
        fm, km = fun(x0 - e)
        smooth = smooth and kp == kinks0 and km == kinks0
        A[:, i] = (fp - fm) / (2.0 * h[i])
    return A, smooth


def _radius(A: FloatArray) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(A))))


# -- the plate stiffness at which the loop loses stability ---------------------------------
def _stiffened(prepared: Prepared, point: OperatingPoint, k: float) -> tuple[Prepared, float]:
    """The scenario with plate stiffness ``k``, the plate moved to keep the static force.

    Returns the modified plan and the contact law's slope ``d f / d depth`` at
    the point (``k`` for Kelvin-Voigt; ``p k d^(p-1) (1 + c rate)`` for
    Hunt-Crossley), in which a semi-implicit Euler step is affine.
    """
    s = prepared.plan.surface
    p = _end_point(prepared, point.q)
    depth0 = float(s.offset - s.normal @ p)
    # the plate's own laws (imptune.sim.laws, as the kernel has them), run as Python
    static = python_twin(laws.normal_force)(s.model, s.stiffness, 0.0, s.exponent, depth0, 0.0)
    depth = python_twin(laws.plate_deflection)(s.model, float(k), s.exponent, static)
    # the rate at the point, as the step sees it
    rate = -float(s.normal @ (prepared.robot.jacobian(point.q) @ point.qd))
    slope = python_twin(laws.normal_slope)(s.model, float(k), s.damping, s.exponent, depth, rate)
    surface = s._replace(stiffness=float(k), offset=float(s.normal @ p + depth))
    plan = prepared.plan._replace(surface=surface)
    return dataclasses.replace(prepared, plan=plan), float(slope)


def _max_stable_stiffness(
    prepared: Prepared,
    gains: FloatArray,
    point: OperatingPoint,
    axes: Sequence[int],
    A0: FloatArray,
    backend: str,
) -> tuple[float, float]:
    """Largest plate stiffness with spectral radius <= 1 at ``point``, and the first
    unstable one the search met (see the module doc); ``(0, 0)`` if none is stable,
    ``(inf, inf)`` if none is unstable within :data:`STIFFNESS_SPAN`."""
    s = prepared.plan.surface
    k0 = float(s.stiffness)

    def direct(k: float) -> FloatArray:
        return _jacobian_at(prepared, gains, point, axes, k, backend)

    if prepared.plan.run.integrator == Kn.SEMI_IMPLICIT_EULER:
        _, u0 = _stiffened(prepared, point, k0)
        _, u1 = _stiffened(prepared, point, 2.0 * k0)
        slope_matrix = (direct(2.0 * k0) - A0) / (u1 - u0)

        def radius(k: float) -> float:
            return _radius(A0 + (_stiffened(prepared, point, k)[1] - u0) * slope_matrix)

    else:

        def radius(k: float) -> float:
            return _radius(direct(k))

    def stable(k: float) -> bool:
        return radius(k) <= 1.0 + NEUTRAL_TOL

    lo = k0
    if not stable(lo):
        while not stable(lo):
            lo /= 4.0
            if lo < k0 / STIFFNESS_SPAN:
                return 0.0, 0.0
        hi = 4.0 * lo
    else:
        hi = 4.0 * lo
        while stable(hi):
            lo, hi = hi, 4.0 * hi
            if hi > k0 * STIFFNESS_SPAN:
                return math.inf, math.inf
    while hi / lo > 1.0 + STIFFNESS_RTOL:
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo, hi


def _jacobian_at(
    prepared: Prepared,
    gains: FloatArray,
    point: OperatingPoint,
    axes: Sequence[int],
    k: float,
    backend: str,
) -> FloatArray:
    """The one-step Jacobian at ``point`` on a plate of stiffness ``k`` (operating point held)."""
    prep, _ = _stiffened(prepared, point, k)
    fun, x0 = _state_map(prep, gains, point, axes, backend)
    return one_step_jacobian(fun, x0, _steps(prep, point, point.q.shape[0], len(axes)))[0]


# -- the certificate -------------------------------------------------------------------------
#: most operating points per contact segment a certificate takes
MAX_POINTS = 1000


def stability(
    scenario: Scenario | str,
    gains: ArrayLike | None = None,
    per_segment: int = 5,
    stiffness_limit: bool = True,
    check_steps: bool = True,
    result: SimulationResult | None = None,
    backend: str = "reference",
) -> StabilityCertificate:
    """Linearise the sampled closed loop at the task's contact operating points.

    Parameters
    ----------
    scenario : Scenario, TOML path or bundled name
    gains : k, b, i or 9 per-axis gains (default: the scenario's ``controller.gains``)
    per_segment : operating points per contact segment (1 to :data:`MAX_POINTS`)
    stiffness_limit : also search the largest stable plate stiffness (the costly part)
    check_steps : repeat each Jacobian at a quarter of the step (``fd_change``)
    result : a run of ``scenario`` with ``gains`` to take the points from
        (default: simulated here)
    backend : the step differentiated: ``"reference"`` (the readable NumPy step,
        :func:`imptune.sim.reference.reference_step`) or ``"kernel"`` (the
        compiled one, the same step to rounding and about 30 times faster)

    Returns
    -------
    StabilityCertificate
    """
    from imptune.infra.errors import InputError
    from imptune.sim.rollout import simulate

    t0 = time.perf_counter()
    scenario = as_scenario(scenario)
    if isinstance(per_segment, bool) or not isinstance(per_segment, (int, np.integer)):
        raise InputError("per_segment", f"must be an integer >= 1, got {per_segment!r}")
    if per_segment < 1:
        raise InputError("per_segment", f"must be >= 1, got {per_segment}")
    if per_segment > MAX_POINTS:
        raise InputError(
            "per_segment",
            f"{per_segment} is more than the limit of {MAX_POINTS} operating points per contact "
            "segment (each is a linearisation of its own)",
        )
    if backend not in ("reference", "kernel"):
        raise InputError("backend", f"must be 'reference' or 'kernel', got {backend!r}")
    if scenario.controller.law != "impedance":
        raise InputError(
            "controller.law",
            "the certificate linearises the impedance law only (the other laws carry state "
            f"of their own), got {scenario.controller.law!r}",
        )
    if scenario.plate.shape != "plane":
        raise InputError(
            "surface.shape",
            f"the certificate handles a plane surface only, got {scenario.plate.shape!r}",
        )
    g = gains_to_axes(scenario.controller.gains if gains is None else gains)
    if g.shape[0] != 1:
        raise InputError("gains", f"one gain vector, got {g.shape[0]}")
    g = g[0]
    prepared = prepare(scenario)
    if result is None:
        result = simulate(scenario, g)
    notes = []
    if result.diverged:
        notes.append(f"the run diverged ({result.status}); points taken before that")
    sensor = scenario.sensor
    if sensor.noisy or sensor.pose_delay or sensor.force_delay:
        notes.append(
            "the certificate is for the loop with an ideal sensor: the [sensor] table's noise "
            "and delay are left out (a delay adds states the one-step map does not carry, and "
            "lowers the margin; check a delayed loop by simulation)"
        )
    n = prepared.robot.n_joints
    axes = [a for a in range(3) if g[6 + a] != 0.0]
    state = [f"q{j + 1}" for j in range(n)] + [f"qd{j + 1}" for j in range(n)]
    state += [f"integral_{'xyz'[a]}" for a in axes]
    dt = prepared.plan.run.dt
    certs, brackets = [], []
    for point in operating_points(prepared, result, per_segment):
        fun, x0 = _state_map(prepared, g, point, axes, backend)
        h = _steps(prepared, point, n, len(axes))
        A, smooth = one_step_jacobian(fun, x0, h)
        change = math.nan
        if check_steps:
            A4, smooth4 = one_step_jacobian(fun, x0, h / 4.0)
            change = float(np.max(np.abs(A - A4)))
            smooth = smooth and smooth4
        eig = np.linalg.eigvals(A)
        k_max, k_over = math.nan, math.nan
        if stiffness_limit:
            k_max, k_over = _max_stable_stiffness(prepared, g, point, axes, A, backend)
        certs.append(
            PointCertificate(
                point=point,
                spectral_radius=float(np.max(np.abs(eig))),
                modes=modes_of(eig, dt),
                fd_change=change,
                max_stable_stiffness=k_max,
                limit_check=None,
                smooth=smooth,
            )
        )
        brackets.append(k_over)
    # the limiting point: its bracket checked by Jacobians taken afresh at both ends
    finite = [i for i, c in enumerate(certs) if 0.0 < c.max_stable_stiffness < math.inf]
    if stiffness_limit and finite:
        i = min(finite, key=lambda i: certs[i].max_stable_stiffness)
        c = certs[i]
        check = tuple(
            _radius(_jacobian_at(prepared, g, c.point, axes, k, backend))
            for k in (c.max_stable_stiffness, brackets[i])
        )
        certs[i] = dataclasses.replace(c, limit_check=check)
    if not certs:
        notes.append("no contact operating point: the run never pressed on the plate")
    if any(not c.smooth for c in certs):
        notes.append(
            "at some points the difference stencil crossed a kink (contact or a torque "
            "limit): their Jacobian is not a derivative"
        )
    for c in certs:
        if c.max_stable_stiffness == 0.0:
            d = c.dominant
            notes.append(
                f"at t = {c.point.t:.3f} s the loop is unstable at every plate stiffness down "
                f"to 1/{STIFFNESS_SPAN:.0e} of the plate's (k_max 0): its growing mode "
                f"(|z| = {d.magnitude:.7f}, wn = {d.wn:.4g} rad/s, zeta = {d.zeta:.3g}) is "
                "the controller's, not the contact's"
            )
    if any(abs(c.dominant.magnitude - 1.0) <= NEUTRAL_TOL for c in certs):
        notes.append(
            f"the dominant mode has |z| within {NEUTRAL_TOL:g} of 1 (a rate below "
            f"{NEUTRAL_TOL / dt:.3g} 1/s): a direction without stiffness, or an integral "
            "pressing on a stiff plate; counted as (neutrally) stable"
        )
    plate = scenario.plate
    return StabilityCertificate(
        scenario=scenario.name,
        gains=g,
        dt=dt,
        integrator=scenario.simulation.integrator,
        plate_model=plate.model,
        plate_stiffness=float(plate.stiffness),
        plate_damping=float(plate.damping_value),
        points=certs,
        state=state,
        elapsed_s=time.perf_counter() - t0,
        notes=notes,
    )


def stability_metrics(
    result: SimulationResult, names: Iterable[str] = STABILITY_METRICS
) -> dict[str, float]:
    """The stability metrics ``names`` of a run's gains (computed only when asked).

    The spectral radius alone (``stability_margin``) costs a Jacobian per
    operating point; ``stable_stiffness_ratio`` adds one more (the stiffness
    search of semi-implicit Euler; RK4's differentiates at every trial). Five
    points per contact segment, the compiled step (``backend="kernel"``), no
    step-size check: about the cost of the simulation itself on the paper
    scenario.
    """
    names = [n for n in names if n in STABILITY_METRICS]
    if not names:
        return {}
    if result.diverged:
        return {n: math.nan for n in names}
    cert = stability(
        result.scenario,
        result.gains,
        stiffness_limit="stable_stiffness_ratio" in names,
        check_steps=False,
        result=result,
        backend="kernel",
    )
    return {n: cert.metrics[n] for n in names}


def requested(names: Iterable[str]) -> list[str]:
    """The stability metrics among ``names`` (e.g. the metrics of a scenario's limits)."""
    return [n for n in names if n in STABILITY_METRICS]


def add_requested_metrics(result: SimulationResult, names: Iterable[str]) -> SimulationResult:
    """Put the stability metrics among ``names`` into ``result.metrics`` (in place)."""
    wanted = requested(names)
    if wanted:
        result.metrics.update(stability_metrics(result, wanted))
    return result
