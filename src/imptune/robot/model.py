"""Frozen description of a serial robot: revolute and prismatic joints, rigid links.

The chain is :class:`imptune.robot.chain.JointChain` (joint placements and
axes); a standard D-H table is one way to give it. The model is immutable:
what changes during a simulation lives in work buffers
(:class:`imptune.robot.kernels.Workspace`). Methods evaluate one state on
NumPy arrays in SI units through the compiled kernels.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imptune.robot import kernels as K
from imptune.robot.chain import JointChain

FloatArray = NDArray[np.float64]


def _frozen(a: ArrayLike, shape: tuple[int, ...], name: str, finite: bool = True) -> FloatArray:
    arr = np.array(a, dtype=np.float64)
    if arr.shape != shape:
        raise ValueError(f"{name}: expected shape {shape}, got {arr.shape}")
    if np.any(np.isnan(arr)) or (finite and not np.all(np.isfinite(arr))):
        raise ValueError(f"{name}: must be finite" if finite else f"{name}: must not be NaN")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False, kw_only=True)
class RobotModel:
    """A serial chain of ``n`` revolute or prismatic joints.

    Give the chain either as a standard D-H table ``dh`` or as a
    :class:`~imptune.robot.chain.JointChain` ``chain`` (see that module for
    the frame convention: joint ``i`` acts at frame ``i``, link ``i``'s data
    are in frame ``i+1``).

    Parameters
    ----------
    name : str
    dh : (n, 4) array, optional
        Standard D-H rows ``[a, alpha, d, theta_offset]`` [m, rad, m, rad];
        ``{i-1}A_i = Rz(q_i + offset) Tz(d) Tx(a) Rx(alpha)`` (paper eqs. 1-2).
        When given it defines ``chain``.
    chain : JointChain, optional
        The general chain (required when ``dh`` is not given).
    mass : (n,) [kg]
    com : (n, 3) [m]
        Centre of mass of link ``i`` in frame ``i+1`` (D-H frame ``i``, paper eq. 3).
    inertia : (n, 3, 3) [kg m^2]
        Inertia tensor of link ``i`` about its centre of mass, in frame ``i+1``.
    gravity_vector : (3,) [m/s^2]
        Gravity acceleration in the world frame (``gravity(q)`` is the torque).
    armature : (n,) [kg m^2 or kg]
        Reflected rotor inertia of each joint, added to the mass matrix diagonal.
    damping : (n,) [N m s/rad or N s/m]
        Viscous joint damping; the simulation adds ``damping * qd`` to the bias
        torques (the rigid-body methods below leave it out, as Pinocchio does).
    position_limits : (n, 2), velocity_limit : (n,), effort_limit : (n,)
        Joint limits from the description file (``inf`` where none).
    base : (4, 4)
        World pose of frame 0.
    tool : (3,) [m]
        End point in frame ``n``.
    joint_names : tuple of str
    base_frame, tip_frame : str
        The description file's names of frame 0 and frame ``n`` ("" for D-H models).
    """

    name: str
    mass: FloatArray
    com: FloatArray
    inertia: FloatArray
    dh: FloatArray | None = None
    chain: JointChain | None = None
    gravity_vector: FloatArray = field(default_factory=lambda: np.array([0.0, 0.0, -9.81]))
    armature: FloatArray | None = None
    damping: FloatArray | None = None
    position_limits: FloatArray | None = None
    velocity_limit: FloatArray | None = None
    effort_limit: FloatArray | None = None
    base: FloatArray | None = None
    tool: FloatArray | None = None
    joint_names: tuple[str, ...] | None = None
    base_frame: str = ""
    tip_frame: str = ""

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        if self.dh is not None:
            if self.chain is not None:
                raise ValueError("dh, chain: give one of them (dh defines the chain)")
            dh = np.asarray(self.dh, dtype=float)
            if dh.ndim != 2 or dh.shape[1] != 4 or dh.shape[0] < 1:
                raise ValueError(f"dh: expected shape (n, 4) with n >= 1, got {dh.shape}")
            set_(self, "dh", _frozen(dh, dh.shape, "dh"))
            set_(self, "chain", JointChain.from_dh(self.dh))
        elif self.chain is None:
            raise ValueError("dh, chain: give one of them")
        n = self.chain.n_joints
        set_(self, "mass", _frozen(self.mass, (n,), "mass"))
        set_(self, "com", _frozen(self.com, (n, 3), "com"))
        set_(self, "inertia", _frozen(self.inertia, (n, 3, 3), "inertia"))
        set_(self, "gravity_vector", _frozen(self.gravity_vector, (3,), "gravity_vector"))
        defaults = {
            "armature": (np.zeros(n), (n,), True),
            "damping": (np.zeros(n), (n,), True),
            "position_limits": (np.tile([-np.inf, np.inf], (n, 1)), (n, 2), False),
            "velocity_limit": (np.full(n, np.inf), (n,), False),
            "effort_limit": (np.full(n, np.inf), (n,), False),
            "base": (np.eye(4), (4, 4), True),
            "tool": (np.zeros(3), (3,), True),
        }
        for name, (default, shape, finite) in defaults.items():
            value = getattr(self, name)
            set_(self, name, _frozen(default if value is None else value, shape, name, finite))
        names = self.joint_names or tuple(f"joint{i + 1}" for i in range(n))
        if len(names) != n:
            raise ValueError(f"joint_names: expected {n} names, got {len(names)}")
        set_(self, "joint_names", tuple(str(s) for s in names))
        if np.any(self.mass < 0):
            raise ValueError("mass: must be >= 0 for every link")
        for name in ("armature", "damping"):
            if np.any(getattr(self, name) < 0):
                raise ValueError(f"{name}: must be >= 0 for every joint")
        for name in ("velocity_limit", "effort_limit"):
            if np.any(getattr(self, name) <= 0):
                raise ValueError(f"{name}: must be > 0 for every joint (inf for none)")
        if np.any(self.position_limits[:, 0] > self.position_limits[:, 1]):
            raise ValueError("position_limits: each row must be [lower, upper], lower <= upper")
        for i, I in enumerate(self.inertia):
            if not np.allclose(I, I.T, atol=1e-12):
                raise ValueError(f"inertia[{i}]: must be symmetric")
            ev = np.linalg.eigvalsh(I)
            if ev.min() < -1e-12:
                raise ValueError(f"inertia[{i}]: must be positive semi-definite")
            # the triangle inequality of principal moments is not enforced:
            # published data sets (PUMA 560 link 3) violate it slightly.
        Rb = self.base[:3, :3]
        if not np.allclose(Rb @ Rb.T, np.eye(3), atol=1e-9) or np.linalg.det(Rb) < 0:
            raise ValueError("base: the rotation part must be a proper rotation matrix")

    # -- sizes and packed arrays -------------------------------------------------
    @property
    def n_joints(self) -> int:
        return self.chain.n_joints

    @property
    def packed_joints(self) -> FloatArray:
        """The chain packed for the kernels, shape (n, 17) (:mod:`imptune.robot.kernels`)."""
        return np.ascontiguousarray(self.chain.packed())

    @property
    def packed_dh(self) -> FloatArray:
        """``dh`` with ``cos(alpha), sin(alpha)`` appended, shape (n, 6); (0, 6) without D-H."""
        if self.dh is None:
            return np.zeros((0, 6))
        a = self.dh[:, 1]
        return np.ascontiguousarray(np.column_stack([self.dh, np.cos(a), np.sin(a)]))

    @property
    def base_R(self) -> FloatArray:
        return np.ascontiguousarray(self.base[:3, :3])

    @property
    def base_p(self) -> FloatArray:
        return np.ascontiguousarray(self.base[:3, 3])

    def workspace(self) -> K.Workspace:
        return K.Workspace(self.n_joints)

    def _q(self, q: ArrayLike, name: str = "q") -> FloatArray:
        arr = np.ascontiguousarray(q, dtype=np.float64)
        if arr.shape != (self.n_joints,):
            raise ValueError(f"{name}: expected shape ({self.n_joints},), got {arr.shape}")
        return arr

    def _kin(self, q: FloatArray) -> K.Workspace:
        ws = self.workspace()
        K.kinematics_for_dynamics(
            self.packed_joints,
            self.base_R,
            self.base_p,
            self.com,
            self.inertia,
            q,
            ws.R,
            ws.o,
            ws.z,
            ws.c,
            ws.Iw,
        )
        return ws

    # -- kinematics --------------------------------------------------------------
    def frames(self, q: ArrayLike) -> FloatArray:
        """World poses of frames 0..n, shape (n+1, 4, 4)."""
        ws = self._kin(self._q(q))
        T = np.zeros((self.n_joints + 1, 4, 4))
        T[:, :3, :3] = ws.R
        T[:, :3, 3] = ws.o
        T[:, 3, 3] = 1.0
        return T

    def tip_pose(self, q: ArrayLike) -> FloatArray:
        """World pose (4, 4) of the tool frame: frame n moved to the end point."""
        T = self.frames(q)[-1]
        T[:3, 3] = T[:3, :3] @ self.tool + T[:3, 3]
        return T

    def joint_axes(self, q: ArrayLike) -> FloatArray:
        """World axis of each joint, shape (n, 3)."""
        return self._kin(self._q(q)).z.copy()

    def fk(self, q: ArrayLike) -> FloatArray:
        """End point in the world frame (paper eq. 13), shape (3,) [m]."""
        ws = self._kin(self._q(q))
        p = np.zeros(3)
        K.end_point(ws.R, ws.o, self.tool, p)
        return p

    def jacobian(self, q: ArrayLike) -> FloatArray:
        """End-point translational Jacobian d(fk)/dq (paper eq. 14), shape (3, n)."""
        ws = self._kin(self._q(q))
        p = np.zeros(3)
        K.end_point(ws.R, ws.o, self.tool, p)
        J = np.zeros((3, self.n_joints))
        K.point_jacobian(self.packed_joints, ws.z, ws.o, p, J)
        return J

    def spatial_jacobian(self, q: ArrayLike) -> FloatArray:
        """End-point Jacobian, shape (6, n): linear velocity rows, then angular (world)."""
        ws = self._kin(self._q(q))
        p = np.zeros(3)
        K.end_point(ws.R, ws.o, self.tool, p)
        J = np.zeros((6, self.n_joints))
        joints = self.packed_joints
        K.point_jacobian(joints, ws.z, ws.o, p, J[:3])
        Jw = np.zeros((3, self.n_joints))
        K.angular_jacobian(joints, ws.z, Jw)
        J[3:] = Jw
        return J

    def jacobian_dot_qd(self, q: ArrayLike, qd: ArrayLike) -> FloatArray:
        """End-point acceleration at zero joint acceleration, ``Jdot qd``, shape (3,)."""
        ws = self._kin(self._q(q))
        p = np.zeros(3)
        K.end_point(ws.R, ws.o, self.tool, p)
        out = np.zeros(3)
        K.end_point_bias_acceleration(self.packed_joints, ws.z, ws.o, p, self._q(qd, "qd"), out)
        return out

    # -- dynamics ----------------------------------------------------------------
    def mass_matrix(self, q: ArrayLike) -> FloatArray:
        """Joint-space mass matrix M(q) (paper eq. 5), shape (n, n) [kg m^2]."""
        ws = self._kin(self._q(q))
        K.mass_matrix(
            self.packed_joints,
            ws.z,
            ws.o,
            ws.c,
            ws.Iw,
            self.mass,
            self.armature,
            ws.M,
            ws.rnea_work,
        )
        return ws.M.copy()

    def inverse_dynamics(self, q: ArrayLike, qd: ArrayLike, qdd: ArrayLike) -> FloatArray:
        """Joint torques ``M qdd + C qd + g`` (paper eq. 4 without tau_e), shape (n,) [N m]."""
        q_ = self._q(q)
        ws = self._kin(q_)
        tau = np.zeros(self.n_joints)
        K.rnea(
            self.packed_joints,
            ws.z,
            ws.o,
            ws.c,
            ws.Iw,
            self.mass,
            self.armature,
            self.gravity_vector,
            self._q(qd, "qd"),
            self._q(qdd, "qdd"),
            1.0,
            tau,
            ws.rnea_work,
        )
        return tau

    def bias_forces(self, q: ArrayLike, qd: ArrayLike) -> FloatArray:
        """Coriolis/centrifugal plus gravity torques ``C(q, qd) qd + g(q)``, shape (n,)."""
        return self.inverse_dynamics(q, qd, np.zeros(self.n_joints))

    def gravity(self, q: ArrayLike) -> FloatArray:
        """Gravity torques g(q), shape (n,) [N m]."""
        z = np.zeros(self.n_joints)
        return self.inverse_dynamics(q, z, z)

    def forward_dynamics(self, q: ArrayLike, qd: ArrayLike, tau: ArrayLike) -> FloatArray:
        """Joint accelerations ``M^-1 (tau - C qd - g)``, shape (n,) [rad/s^2]."""
        M = self.mass_matrix(q)
        h = self.bias_forces(q, qd)
        try:
            L = np.linalg.cholesky(M)
            singular = np.diag(L).min() ** 2 < 1e-12 * np.abs(np.diag(M)).max()
        except np.linalg.LinAlgError:
            singular = True
        if singular:
            raise ValueError(
                "forward_dynamics: the mass matrix is singular at this q; give the links "
                "physical inertia or the joints an armature"
            )
        rhs = self._q(tau, "tau") - h
        return np.linalg.solve(L.T, np.linalg.solve(L, rhs))

    def potential_energy(self, q: ArrayLike) -> float:
        """Gravitational potential energy ``-sum m_i g . c_i`` [J]."""
        ws = self._kin(self._q(q))
        return float(-np.sum(self.mass[:, None] * ws.c * self.gravity_vector[None, :]))

    def kinetic_energy(self, q: ArrayLike, qd: ArrayLike) -> float:
        """Kinetic energy ``qd^T M qd / 2`` [J]."""
        qd_ = self._q(qd, "qd")
        return float(0.5 * qd_ @ self.mass_matrix(q) @ qd_)

    def with_changes(self, **changes: object) -> RobotModel:
        """A copy with some fields replaced (the model itself never changes).

        A model built from D-H keeps its chain derived from ``dh``; giving
        ``chain`` drops the D-H table.
        """
        if "chain" in changes:
            changes.setdefault("dh", None)
        elif self.dh is not None or changes.get("dh") is not None:
            changes["chain"] = None
        return replace(self, **changes)  # type: ignore[arg-type]
