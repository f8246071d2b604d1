"""Joint compliance under gravity: a lumped-mass torque model, loaded poses and compensation.

Heavy arms sag: each joint's drive (gearbox, belt, motor servo stiffness) gives a little under the
gravity torque of the links beyond it and of the payload. The model (docs/compliance.md) is the
small-deflection elastic joint of the compliance literature:

    dq_i = c_i * tau_i(q),   i = 2..5,      loaded pose = FK(q + dq(q))

``tau_i(q)`` (N m) is the torque the weight of links ``j >= i`` and the declared payload exerts
about joint axis ``i``: ``tau_i = z_i . ((S_i - M_i o_i) x g)`` with ``S_i = sum m_j com_j``,
``M_i = sum m_j`` (payload included), axis ``z_i`` through ``o_i`` and ``g = 9.80665 m/s^2`` along
the robot base's ``-z``. It is evaluated once, on the nominal geometry at the commanded joints
(one pass: the deflection is 1e-4 rad, the error of neglecting it in the torque is 1e-4 relative),
so the deflection is *linear* in the compliances ``c_i = 1/k_i`` (rad/(N m)); those are the
identified parameters, in units of mrad per kN m (1e-6 rad/(N m): ``c = 1`` is ``k = 1e6``).

Masses and centres of mass come from the robot file's optional ``[mass]`` table
(docs/robot-file.md): a mass and a centre of mass in DH frame ``i`` (the frame that turns with
joint ``i``) for each link, and the declared payload's mass and centre of mass on the flange.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path

import numpy as np

from ofpcomp.base import M_PER_MM, POLICY, InputError, chunks
from ofpcomp.model._kinematics import Chain
from ofpcomp.model._parameters import Geometry
from ofpcomp.model._robot import RobotModel

#: standard gravity, m/s^2
G = 9.80665
#: joints (1-based) that carry a compliance
JOINTS = (2, 3, 4, 5)
#: one unit of a compliance parameter in the identification problem: 1 mrad/(kN m), rad/(N m)
UNIT = 1e-6
UNIT_NAME = "mrad/kN.m"
#: names of the compliance entries of the identification problem vector
COMPLIANCE_NAMES = tuple(f"compliance{j}" for j in JOINTS)


@dataclass(frozen=True)
class MassModel:
    """Lumped masses of the moving links and the declared payload.

    Attributes
    ----------
    link_mass_kg : (6,) float, mass of link i (the body joint i turns), kg
    link_com_mm : (6, 3) float, its centre of mass in DH frame i, mm
    payload_kg : float, declared payload (tool) mass, kg
    payload_com_mm : (3,) float, its centre of mass in the flange frame, mm
    source : where the numbers come from
    """

    link_mass_kg: np.ndarray
    link_com_mm: np.ndarray
    payload_kg: float = 0.0
    payload_com_mm: np.ndarray = field(default_factory=lambda: np.zeros(3))
    source: str = ""

    def __post_init__(self):
        object.__setattr__(self, "link_mass_kg", np.asarray(self.link_mass_kg, float).reshape(6))
        object.__setattr__(self, "link_com_mm", np.asarray(self.link_com_mm, float).reshape(6, 3))
        object.__setattr__(self, "payload_com_mm",
                           np.asarray(self.payload_com_mm, float).reshape(3))
        object.__setattr__(self, "payload_kg", float(self.payload_kg))
        if np.any(self.link_mass_kg < 0) or self.payload_kg < 0:
            raise ValueError("masses must be non-negative")

    def with_payload(self, kg: float | None = None, com_mm=None) -> "MassModel":
        """Copy with the payload mass and/or centre of mass replaced."""
        if kg is not None and not (np.isfinite(kg) and kg >= 0):
            raise InputError(f"the payload mass must be a non-negative number of kg, got {kg!r}")
        return replace(self, payload_kg=self.payload_kg if kg is None else float(kg),
                       payload_com_mm=self.payload_com_mm if com_mm is None else com_mm)

    def to_dict(self) -> dict:
        return {"link_mass_kg": [float(v) for v in self.link_mass_kg],
                "link_com_mm": [[float(v) for v in r] for r in self.link_com_mm],
                "payload_kg": self.payload_kg,
                "payload_com_mm": [float(v) for v in self.payload_com_mm],
                "source": self.source}

    @classmethod
    def from_dict(cls, d, path: str = "<mass>", where: str = "") -> "MassModel":
        """From a ``[mass]`` table or a calibration's ``compliance.mass_model``."""
        if not isinstance(d, dict):
            raise InputError(f"{where or 'mass'} must be a table/object", file=path)
        m = _numbers(d, "link_mass_kg", (6,), path, where)
        c = _numbers(d, "link_com_mm", (6, 3), path, where)
        pk = _numbers(d, "payload_kg", (), path, where) if "payload_kg" in d else np.float64(0)
        pc = _numbers(d, "payload_com_mm", (3,), path, where) if "payload_com_mm" in d \
            else np.zeros(3)
        if np.any(m < 0) or pk < 0:
            raise InputError(f"{where}masses must be non-negative", file=path)
        return cls(m, c, float(pk), pc, str(d.get("source", "")))


def _numbers(d: dict, key: str, shape: tuple, path: str, where: str) -> np.ndarray:
    v = d.get(key)
    a = None
    if isinstance(v, (list, int, float)) and not isinstance(v, bool):
        try:
            a = np.asarray(v, float)
        except (TypeError, ValueError):
            a = None
    if a is None or a.shape != shape or not np.all(np.isfinite(a)):
        what = "a number" if shape == () else f"numbers of shape {shape}"
        raise InputError(f"'{where}{key}' must be {what}, got {v!r}", file=path)
    return a


def mass_model(robot: RobotModel) -> MassModel:
    """The ``[mass]`` table of the robot's file.

    Raises
    ------
    InputError : the robot file has no ``[mass]`` table (compliance needs one) or it is malformed
    """
    src = robot.source or robot.name
    bundled = resources.files("ofpcomp.robots").joinpath(f"{src}.toml")
    try:
        text = bundled.read_text(encoding="utf-8") if bundled.is_file() else \
            Path(src).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read the robot file for its [mass] table: {exc}",
                         file=src) from None
    table = tomllib.loads(text).get("mass")
    if table is None:
        raise InputError("the robot file has no [mass] table (link masses and centres of mass, "
                         "needed for compliance; see docs/robot-file.md)", file=src)
    return MassModel.from_dict(table, src, "[mass] ")


# ---- the torque model ------------------------------------------------------------------------
def gravity_torque(robot: RobotModel, mass: MassModel, q: np.ndarray) -> np.ndarray:
    """Load torque of gravity about each joint axis.

    The weight of every link beyond joint ``i`` and of the payload, ``-z`` of the robot base,
    taken about joint axis ``i`` (positive = turning the joint positively); the negative gradient
    of the potential energy ``sum m_j g z_j(q)``.

    Parameters
    ----------
    q : (n, 6) model joints, rad

    Returns
    -------
    (n, 6) float, N m (joint 1 of an upright arm has none)

    Computed on the link frames' rows (component-major (n,) arrays): with gravity along ``-z``
    only the x and y of each lever arm count, ``tau_i = z_i . (l_i x g) = G (z_iy l_ix -
    z_ix l_iy)``. Each product and sum is the one a matrix-per-point form (the einsum of the
    centres of mass, the cumulative moments, np.cross) makes, in its order, so the values are
    the same to the bit (but for the sign of an exact zero).
    """
    return _torque_rows(robot, mass, q, 0, 6).T


def _torque_rows(robot: RobotModel, mass: MassModel, q: np.ndarray, lo: int,
                 hi: int) -> np.ndarray:
    """(hi - lo, n) the torques of joints lo + 1 .. hi (:func:`gravity_torque`'s columns lo..hi-1,
    the same bytes), component-major; the joints beyond ``hi`` only for their moments."""
    return _torque_of_frames(robot, mass, _link_rows(robot, q), lo, hi)


def _link_rows(robot: RobotModel, q: np.ndarray) -> np.ndarray:
    """(7, 3, 4, n) rows ``[R | p]`` of DH frames 0..6 of the nominal chain at (n, 6) joints."""
    q = np.atleast_2d(np.asarray(q, float))
    if q.ndim != 2 or q.shape[1] != 6:
        raise ValueError(f"joints must have shape (n, 6), got {q.shape}")
    return Chain(robot).frame_rows(q)


def _point_row(Fk: np.ndarray, a: int, p: np.ndarray) -> np.ndarray:
    """Row ``a`` of ``R p + o`` for a point p (3,) fixed in the frame of rows Fk (3, 4, n):
    ``R[a, 0] p0 + R[a, 1] p1 + R[a, 2] p2 + o[a]`` in that order, (n,)."""
    t = Fk[a, 0] * p[0]
    t += Fk[a, 1] * p[1]
    t += Fk[a, 2] * p[2]
    t += Fk[a, 3]
    return t


def _torque_of_frames(robot: RobotModel, mass: MassModel, F: np.ndarray, lo: int,
                      hi: int) -> np.ndarray:
    """:func:`_torque_rows` from the link frames' rows F (7, 3, 4, n)."""
    c, m = mass.link_com_mm, mass.link_mass_kg
    fl = robot.flange
    v = fl[:3, :3] @ mass.payload_com_mm + fl[:3, 3]  # payload centre in DH frame 6
    M = np.cumsum(m[::-1])[::-1] + mass.payload_kg  # (6,) mass beyond each joint
    n = F.shape[-1]
    pay = np.empty((2, n))  # the payload's first moment (x, y), kg mm
    for a in range(2):
        pay[a] = mass.payload_kg * _point_row(F[6], a, v)
    run, lever, tau = np.empty((2, n)), np.empty((2, n)), np.empty((hi - lo, n))
    for j in range(5, lo - 1, -1):  # link j + 1 (DH frame j + 1); joint j + 1 turns about z_j
        Fj = F[j + 1]
        for a in range(2):
            s = _point_row(Fj, a, c[j])  # the centre of mass of link j + 1, R c + p
            s *= m[j]
            if j == 5:
                run[a] = s
            else:
                run[a] += s  # the links beyond joint j + 1
            if j < hi:
                np.add(run[a], pay[a], out=lever[a])
                lever[a] -= M[j] * F[j, a, 3]  # about the joint's origin
        if j < hi:
            t = F[j, 0, 2] * (lever[1] * -G)  # z . (lever x (0, 0, -G))
            t += F[j, 1, 2] * -(lever[0] * -G)
            tau[j - lo] = t * M_PER_MM
    return tau


def _torque_tangent(robot: RobotModel, mass: MassModel, F: np.ndarray, v: np.ndarray, lo: int,
                    hi: int) -> np.ndarray:
    """(hi - lo, n) the derivative of the torques of joints lo + 1 .. hi along joint directions
    ``v`` (6, n) (``sum_k d tau_j / d q_k v_k``), from the link frames' rows F (7, 3, 4, n).

    With ``L_j`` the first moment of everything beyond joint j about its origin (kg mm) and
    ``g = (0, 0, -G)``: turning joint ``k <= j`` turns ``z_j`` and ``L_j`` together (as if
    gravity turned the other way), ``d tau_j = -z_j . (L_j x (z_k x g))``; turning ``k > j`` turns
    the masses beyond k only, ``d L_j = z_k x L_k``, ``d tau_j = z_j . ((z_k x L_k) x g)``
    (tests/test_compliance.py: against central differences of :func:`gravity_torque`).
    """
    c, m = mass.link_com_mm, mass.link_mass_kg
    fl = robot.flange
    pc = fl[:3, :3] @ mass.payload_com_mm + fl[:3, 3]  # payload centre in DH frame 6
    M = np.cumsum(m[::-1])[::-1] + mass.payload_kg
    n = F.shape[-1]
    run = np.empty((3, n))  # first moment of the links beyond joint j and the payload, kg mm
    for a in range(3):
        run[a] = mass.payload_kg * _point_row(F[6], a, pc)
    L = np.empty((6, 3, n))  # about each joint's origin
    for j in range(5, -1, -1):
        Fj = F[j + 1]
        for a in range(3):
            t = _point_row(Fj, a, c[j])
            t *= m[j]
            run[a] += t
            np.subtract(run[a], M[j] * F[j, a, 3], out=L[j, a])
    Z = F[:6, :, 2]  # (6, 3, n) joint axes
    w = np.zeros((2, n))  # x, y of sum over k <= j of v_k z_k
    u = np.zeros((6, 2, n))  # x, y of sum over k > j of v_k z_k x L_k
    for k in range(5, 0, -1):
        z, l = Z[k], L[k]
        u[k - 1, 0] = u[k, 0] + v[k] * (z[1] * l[2] - z[2] * l[1])
        u[k - 1, 1] = u[k, 1] + v[k] * (z[2] * l[0] - z[0] * l[2])
    out = np.empty((hi - lo, n))
    for j in range(hi):
        z, l = Z[j], L[j]
        w[0] += v[j] * z[0]
        w[1] += v[j] * z[1]
        if j < lo:
            continue
        t = l[2] * (z[0] * w[0] + z[1] * w[1]) - z[2] * (l[0] * w[0] + l[1] * w[1])
        t += z[1] * u[j, 0] - z[0] * u[j, 1]
        out[j - lo] = (G * M_PER_MM) * t
    return out


# ---- the compliance ------------------------------------------------------------------------------
@dataclass(frozen=True)
class JointCompliance:
    """Compliances of joints 2..5 with the mass model they were identified with.

    Attributes
    ----------
    compliance : (4,) float, rad/(N m), joints 2, 3, 4, 5
    mass : the mass model (payload included)
    std : (4,) float standard deviations (rad/(N m)), NaN where not identified; or None
    identified : (4,) bool, which were identified (the rest were fixed); or None
    """

    compliance: np.ndarray
    mass: MassModel
    std: np.ndarray | None = None
    identified: np.ndarray | None = None

    def __post_init__(self):
        object.__setattr__(self, "compliance", np.asarray(self.compliance, float).reshape(4))
        if self.std is not None:
            object.__setattr__(self, "std", np.asarray(self.std, float).reshape(4))
        if self.identified is not None:
            object.__setattr__(self, "identified", np.asarray(self.identified, bool).reshape(4))

    @classmethod
    def from_stiffness(cls, stiffness, mass: MassModel) -> "JointCompliance":
        """From (4,) stiffnesses k2..k5 (N m/rad); ``inf`` is a rigid joint."""
        k = np.asarray(stiffness, float).reshape(4)
        if np.any(~(k > 0)):
            raise InputError(f"stiffnesses must be positive (N m/rad), got {k.tolist()}")
        return cls(1.0 / k, mass)

    @property
    def stiffness(self) -> np.ndarray:
        """(4,) N m/rad (inf where the compliance is zero or negative)."""
        with np.errstate(divide="ignore"):
            return np.where(self.compliance > 0, 1.0 / self.compliance, np.inf)

    def deflection(self, robot: RobotModel, q: np.ndarray) -> np.ndarray:
        """(n, 6) joint deflections (rad) at commanded model joints ``q`` (n, 6), chunk by chunk
        (:data:`ofpcomp.base.CHUNK_POINTS`: the link frames of the torque model, (7, m, 3, 3)
        and (7, m, 3), of one chunk at a time; every point as in one whole-path pass)."""
        q = np.asarray(q, float)
        out = np.zeros(q.shape[:-1] + (6,))
        for sl in chunks(len(q), share=6):  # about 1.5 kB of link frames per point
            out[sl, 1:5] = _torque_rows(robot, self.mass, q[sl], 1, 5).T * self.compliance
        return out

    def deflection_tangent(self, robot: RobotModel, q: np.ndarray):
        """(dq, D dq): the deflection (m, 6) at joints ``q`` (m, 6) - the bytes of
        :meth:`deflection` - and its derivative along itself, ``D(q) dq`` with ``D = d dq/dq``
        (m, 6), from one pass of the link frames (one chunk of points: the caller chunks)."""
        q = np.asarray(q, float)
        F = _link_rows(robot, q)
        d = np.zeros(q.shape[:-1] + (6,))
        d[:, 1:5] = _torque_of_frames(robot, self.mass, F, 1, 5).T * self.compliance
        dd = np.zeros_like(d)
        v = np.ascontiguousarray(d.T)  # (6, m)
        dd[:, 1:5] = _torque_tangent(robot, self.mass, F, v, 1, 5).T * self.compliance
        return d, dd

    def loaded(self, robot: RobotModel, q: np.ndarray) -> np.ndarray:
        """(n, 6) joints the arm takes under gravity when commanded to ``q`` (n, 6)."""
        q = np.atleast_2d(np.asarray(q, float))
        return q + self.deflection(robot, q)

    # ---- calibration file block -------------------------------------------------------------
    def to_dict(self) -> dict:
        """The calibration file's ``compliance`` block."""
        d = {"model": "joint compliance under gravity, dq_i = c_i tau_i(q)",
             "joints": list(JOINTS),
             "compliance_rad_per_Nm": [float(v) for v in self.compliance],
             "stiffness_Nm_per_rad": [None if not np.isfinite(v) else float(v)
                                      for v in self.stiffness]}
        if self.std is not None:
            d["std_rad_per_Nm"] = [None if not np.isfinite(v) else float(v) for v in self.std]
        if self.identified is not None:
            d["identified"] = [bool(v) for v in self.identified]
        d["payload_kg"] = self.mass.payload_kg
        d["payload_com_mm"] = [float(v) for v in self.mass.payload_com_mm]
        d["mass_model"] = self.mass.to_dict()
        return d

    @classmethod
    def from_dict(cls, d, path: str = "<calibration>") -> "JointCompliance":
        """From a calibration's ``compliance`` block; InputError names the field."""
        if not isinstance(d, dict):
            raise InputError("'compliance' must be an object", file=path)
        if d.get("joints") != list(JOINTS):
            raise InputError(f"'compliance.joints' must be {list(JOINTS)}, got "
                             f"{d.get('joints')!r}", file=path)
        c = _numbers(d, "compliance_rad_per_Nm", (4,), path, "compliance.")
        std = None
        if d.get("std_rad_per_Nm") is not None:
            v = d["std_rad_per_Nm"]
            if not isinstance(v, list) or len(v) != 4:
                raise InputError("'compliance.std_rad_per_Nm' must be a list of 4", file=path)
            std = np.array([np.nan if x is None else x for x in v], float)
        ident = d.get("identified")
        if ident is not None and (not isinstance(ident, list) or len(ident) != 4):
            raise InputError("'compliance.identified' must be a list of 4 booleans", file=path)
        mass = MassModel.from_dict(d.get("mass_model"), path, "compliance.mass_model.")
        return cls(c, mass, std, None if ident is None else np.array(ident, bool))


# ---- compensation ----------------------------------------------------------------------------
#: fixed-point iterations of :func:`unload` and their convergence threshold (rad)
MAX_FIXED_POINT, FIXED_POINT_TOL = POLICY.deflection_max_iter, POLICY.deflection_tol_rad


def unload(robot: RobotModel, compliance: JointCompliance, q_loaded: np.ndarray, *,
           loaded: bool = False):
    """Commanded joints ``q`` with ``q + dq(q) = q_loaded``, by fixed point ``q <- q_l - dq(q)``.

    The map contracts by ``|D| = |c d tau/dq|`` (about 1e-4). The first pass makes the first
    two updates at once: ``q_l - dq(q_l - dq(q_l))`` to first order, ``q_l - dq + D dq`` with
    ``D dq`` the deflection's derivative along itself (:meth:`JointCompliance.
    deflection_tangent`; the second-order rest is ``|dq''| |dq|^2``, about 1e-12 rad), so
    a second pass's update is at 1e-15 rad and the third verifies it (a joint-error model
    without that derivative - joint harmonics, alone or with the compliance - starts with the
    plain update ``q_l - dq(q_l)``). Each pass after the first
    evaluates the deflection at the current ``q`` once and gives both its loaded joints
    ``q + dq(q)`` and the next update; ``q`` is returned when its loaded joints are within
    :data:`FIXED_POINT_TOL` of ``q_loaded`` everywhere (the largest ``|q + dq(q) - q_l|``
    over the path: a whole-path test, so every point gets the same updates however the path
    is cut).

    Returns
    -------
    q : (n, 6) float, iterations : int (updates of q), and with ``loaded`` the (n, 6) joints
    ``q + dq(q)`` the arm takes at q - the bytes of :meth:`JointCompliance.loaded` of q, from
    the pass that verified q (a re-measuring needs no pass of its own)
    """
    q_l = np.atleast_2d(np.asarray(q_loaded, float))
    parts = chunks(len(q_l), share=6)  # whole-path arrays: q_l, q, the next q (and q + dq(q))
    q = np.empty_like(q_l)
    tangent = getattr(compliance, "deflection_tangent", None)  # joint harmonics: plain updates
    for sl in parts:  # the first two updates from one pass: q_l - dq(q_l - dq) to first order
        if tangent is None:
            q[sl] = q_l[sl] - compliance.deflection(robot, q_l[sl])
        else:
            d, dd = tangent(robot, q_l[sl])
            q[sl] = q_l[sl] - d + dd
    q_new = np.empty_like(q_l)
    q_dq = np.empty_like(q_l) if loaded else None
    for it in range(1, MAX_FIXED_POINT + 1):
        err = np.float64(0.0)
        for sl in parts:
            d = compliance.deflection(robot, q[sl])
            reach = q[sl] + d  # the loaded joints of q
            # a point without joints (NaN) stays NaN and does not hold the others' passes
            err = np.fmax(err, np.fmax.reduce(np.abs(reach - q_l[sl]), axis=None, initial=0.0))
            if q_dq is not None:
                q_dq[sl] = reach
            q_new[sl] = q_l[sl] - d
        if err <= FIXED_POINT_TOL or it == MAX_FIXED_POINT:
            return (q, it, q_dq) if loaded else (q, it)
        q, q_new = q_new, q


def parse_stiffness(text: str) -> np.ndarray:
    """``"K2,K3,K4,K5"`` (N m/rad) -> (4,) float; InputError otherwise."""
    try:
        k = np.array([float(v) for v in str(text).replace(" ", "").split(",")])
    except ValueError:
        k = np.array([])
    if k.shape != (4,) or np.any(~(k > 0)):
        raise InputError(f"--stiffness must be four positive numbers K2,K3,K4,K5 (N m/rad), "
                         f"got {text!r}")
    return k


#: default stiffnesses K2..K5 of ``simulate --compliance`` (N m/rad): a few tenths of a
#: millimetre of sag left to a geometric calibration of the M-710iC/50 (docs/compliance.md)
DEFAULT_STIFFNESS = np.array([1e7, 5e6, 2e6, 2e6])


def describe(compliance: JointCompliance) -> str:
    """One line for the command output: stiffness and standard deviation per joint."""
    parts = []
    for j, c, s, k, ok in zip(JOINTS, compliance.compliance,
                              compliance.std if compliance.std is not None else [np.nan] * 4,
                              compliance.stiffness,
                              compliance.identified if compliance.identified is not None
                              else [True] * 4):
        if not ok:
            parts.append(f"J{j} fixed")
            continue
        sd = f" +- {s / UNIT:.3g}" if np.isfinite(s) else ""
        ks = f"{k:.3g} N m/rad" if np.isfinite(k) else "rigid"
        parts.append(f"J{j} {c / UNIT:.4g}{sd} {UNIT_NAME} (k = {ks})")
    return (f"compliance (payload {compliance.mass.payload_kg:g} kg): " + "; ".join(parts))


def predictor(result, robot: RobotModel):
    """Position predictor of an :class:`ofpcomp.identify._identify.IdentifyResult`, compliance (and
    joint harmonics: its calibration's :meth:`joint_model`) included.

    Returns
    -------
    predict(q, target) -> (n, 3) mm for (n, 6) commanded model joints (rad) and (n,) reflector
    ids, from the result's problem vector (DH deviations, ``meas_T_base``, reflectors) and its
    compliance block when there is one.
    """
    x = np.asarray(result.x, float)
    chain = Chain(robot, Geometry(x[:30].reshape(5, 6), x[30:36]))
    jc = result.calibration.joint_model()  # compliance and/or joint harmonics
    offsets = {k: np.asarray(v, float) for k, v in result.calibration.targets.items()}

    def predict(q: np.ndarray, target) -> np.ndarray:
        ids = np.asarray(target, dtype=object).tolist()
        unknown = set(ids) - set(offsets)
        if unknown:
            raise ValueError(f"reflector(s) {', '.join(sorted(map(str, unknown)))} were not in "
                             f"the calibration data")
        q = np.atleast_2d(np.asarray(q, float))
        t = np.array([offsets[k] for k in ids]).reshape(-1, 3)
        return chain.points(q if jc is None else jc.loaded(robot, q), t)

    return predict
