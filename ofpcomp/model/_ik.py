"""Inverse kinematics of any 6R robot file: all branches of the nominal arm, then Newton
refinement onto a model with deviations.

Three families (:func:`ik_family`), one result (:class:`Branches`, eight branches per pose):

* ``spherical`` - the industrial 6R form of the bundled FANUC arms (KUKA, ABB, Yaskawa too):
  alpha1, alpha3, alpha4, alpha5 = +-90 deg, alpha2 = 0 or 180 deg (joints 2 and 3 parallel),
  a4 = a5 = d5 = 0 and no beta (joints 4, 5, 6 meet in the wrist centre): closed form here;
* ``ur`` - three parallel axes and an offset wrist (Universal Robots): closed form in
  :mod:`ofpcomp.model._ik_ur`;
* ``numeric`` - any other table: multi-start Newton at anchor points of the batch, then
  continuation from solved neighbours (:func:`numeric_branches`, at the end of this module).

Branches are indexed by three bits:

* bit 2 (value 4): shoulder - J1 facing the wrist centre (``front``) or turned away (``back``);
* bit 1 (value 2): elbow - the J3 axis above (``up``) or below (``down``) the line from the J2
  axis to the wrist centre;
* bit 0 (value 1): wrist - ``noflip`` (controller J5 >= 0) or ``flip`` (J5 < 0), J5 taken in
  [-180, 180) deg (a whole turn of J5 is the same wrist).

The bit is the sign choice of the formula, so a branch is continuous along a path; the label of
each solution is worked out geometrically from the solution itself (:func:`branch_index`; they
agree except exactly at the singular boundaries, where the two solutions coincide). Shoulder:
J1's x axis towards O5 (the point where the J5 and J6 axes meet; the wrist centre of a spherical
wrist); elbow: the side of the J3 axis against the line from the J2 axis to O4 (the end of the
arm plane), mirrored seen from the back. The numeric family defines its branches by these
labels. FANUC's CONFIG letters: wrist ``N`` = flip (J5 < 0), ``F`` = noflip; ``U``/``D`` elbow
up/down; ``T``/``B`` front/back (the rpi client and RoboDK, docs/formats.md 1.8; secondary
sources, to check in ROBOGUIDE).

After calibration the wrist is no longer spherical; :func:`refine` takes the closed-form (or any)
seed onto the identified model by batched Newton steps on the exact 6x6 geometric Jacobian,
switching to damped least squares near singularities.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import ofpcomp.model._ik_ur as ik_ur
from ofpcomp.model._kinematics import Chain, pose_error
from ofpcomp.model._parameters import Geometry
from ofpcomp.model._robot import RobotModel
from ofpcomp.base import POLICY, chunks, invert

BRANCH_LABELS = tuple(
    f"{'back' if b & 4 else 'front'} {'down' if b & 2 else 'up'} {'flip' if b & 1 else 'noflip'}"
    for b in range(8)
)
#: length (mm) that weighs rotation errors against position errors in damped steps
ROT_SCALE_MM = 1000.0
#: |sin q5| below which a pose counts as near the wrist singularity (q5 within ~2 deg of 0)
SINGULAR_Q5 = np.deg2rad(2.0)


def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def _fits_spherical(dh: np.ndarray) -> bool:
    th, d, a, al, be = dh
    s = np.sin(al)
    tol = POLICY.structure_tol
    return bool(
        np.all(np.abs(np.abs(s[[0, 2, 3, 4]]) - 1) < tol)
        and abs(s[1]) < tol
        and abs(a[3]) < tol
        and abs(a[4]) < tol
        and abs(d[4]) < tol
        and np.all(be == 0)
    )


def ik_family(robot: RobotModel) -> str:
    """``"spherical"``, ``"ur"`` (both closed form) or ``"numeric"`` (module docstring)."""
    if _fits_spherical(robot.dh):
        return "spherical"
    return "ur" if ik_ur.fits_ur(robot.dh) else "numeric"


def check_closed_form(robot: RobotModel) -> None:
    """Raise ``ValueError`` unless ``robot``'s nominal table has a closed form (spherical wrist
    or UR family); every other table is solved numerically by :func:`nominal_branches`."""
    if ik_family(robot) == "numeric":
        raise ValueError(f"robot {robot.name}: no closed-form IK for this table "
                         "(nominal_branches solves it numerically)")


def lateral_offset(robot: RobotModel) -> float:
    """mm: offset of O5 from the plane of the arm along the J2 axis (0 for the FANUC arms).

    Spherical: ``d2 + cos(alpha2) d3``; UR: ``d2 + c2 d3 + c2 c3 d4``; numeric: taken as the UR
    form (the shoulder distance of such arms is an estimate)."""
    d, al = robot.dh[1], robot.dh[3]
    if _fits_spherical(robot.dh):
        return float(d[1] + np.cos(al[1]) * d[2])
    return ik_ur.lateral_offset(robot.dh)


@dataclass
class Branches:
    """All closed-form solutions of a batch of poses.

    Attributes
    ----------
    q
        (n, 8, 6) model joints (rad), wrapped to (-pi, pi]. Where the wrist centre is out of
        reach the arm is stretched towards it (the nearest configuration): a good seed for a
        model with deviations, whose reach differs slightly.
    reachable
        (n, 8) bool: the branch reaches the pose exactly on the nominal table.
    wrist_centre
        (n, 3) mm, O5 (the wrist centre of a spherical wrist) of each pose in the base frame,
        the same for every branch of a closed form; None for the numeric family, where it
        depends on the branch.
    labels
        (n, 8) str, computed on demand (see module docstring).
    """

    q: np.ndarray
    reachable: np.ndarray
    wrist_centre: np.ndarray | None = None
    robot: RobotModel | None = None

    @property
    def labels(self) -> np.ndarray:
        """(n, 8) str: geometric label of each solution; empty where unreachable."""
        return np.where(self.reachable, branch_labels(self.robot, self.q), "")


def closed_form(robot: RobotModel, base_T_flange: np.ndarray, q4_ref=None,
                branches=range(8)) -> Branches:
    """Closed-form IK of the nominal arm (spherical wrist or UR family).

    Parameters
    ----------
    robot
        Nominal robot (see :func:`check_closed_form`).
    base_T_flange
        (n, 4, 4) DH frame-6 poses in the robot base frame (no base/tool/flange transforms).
    q4_ref
        (n,) q4 used at the wrist singularity of the spherical wrist (default 0), where only
        q4 + q6 is determined (the UR family holds q6 at 0 there).
    branches
        Branch indices to solve; the others stay NaN and unreachable.
    """
    check_closed_form(robot)
    T = np.asarray(base_T_flange, dtype=float).reshape(-1, 4, 4)
    if ik_family(robot) == "ur":
        q, ok, O5 = ik_ur.solve(robot.dh, T, _rx, _wrap, branches)
        return Branches(q, ok, O5, robot)
    return _spherical(robot, T, q4_ref, branches)


def nominal_branches(robot: RobotModel, base_T_flange: np.ndarray,
                     branches=range(8)) -> Branches:
    """All branches of the nominal arm for DH frame-6 poses (n, 4, 4), any 6R table: the
    closed form where there is one, else :func:`numeric_branches`."""
    if ik_family(robot) != "numeric":
        return closed_form(robot, base_T_flange, branches=branches)
    T = np.asarray(base_T_flange, dtype=float).reshape(-1, 4, 4)
    q, ok = numeric_branches(robot, T, branches)
    return Branches(q, ok, None, robot)


def _spherical(robot: RobotModel, T: np.ndarray, q4_ref, branches) -> Branches:
    n = len(T)
    off, d, a, al, _ = robot.dh
    sa = np.sign(np.sin(al))
    eps = np.cos(al[1])  # +-1
    R6, o6 = T[:, :3, :3], T[:, :3, 3]
    # wrist centre: W = o6 - d6 z5 - a6 x6, z5 = R6 @ Rx(alpha6)^T e_z
    z5 = R6 @ np.array([0.0, np.sin(al[5]), np.cos(al[5])])
    W = o6 - d[5] * z5 - a[5] * R6[:, :, 0]
    # joint 1: sa1 * r * sin(theta1 - phi) = L (lateral offset d2 + eps d3)
    L = d[1] + eps * d[2]
    r = np.hypot(W[:, 0], W[:, 1])
    phi = np.arctan2(W[:, 1], W[:, 0])
    k = np.clip(L / (sa[0] * np.maximum(r, 1e-300)), -1.0, 1.0)
    reach1 = r >= abs(L)
    th1 = np.stack([phi + np.arcsin(k), phi + np.pi - np.arcsin(k)])  # (2, n): front, back
    # planar 2-link problem in frame 1
    u = np.array([a[2], -eps * sa[2] * d[3]])
    L3, psi = np.hypot(*u), np.arctan2(u[1], u[0])
    q = np.full((n, 8, 6), np.nan)
    ok = np.zeros((n, 8), bool)
    c1, s1 = np.cos(th1), np.sin(th1)
    R6x = (R6.reshape(-1, 3) @ _rx(al[5]).T).reshape(n, 3, 3)  # R6 @ Rx(alpha6)^T, one gemm
    wanted = set(int(b) for b in branches)
    nominal = Chain(robot)
    for i1 in range(2):
        if not any(b >> 2 == i1 for b in wanted):
            continue
        o1 = np.stack([a[0] * c1[i1], a[0] * s1[i1], np.full(n, d[0])], 1)
        x1 = np.stack([c1[i1], s1[i1], np.zeros(n)], 1)
        z1 = np.stack([np.sin(al[0]) * s1[i1], -np.sin(al[0]) * c1[i1], np.full(n, np.cos(al[0]))], 1)
        y1 = np.cross(z1, x1)
        v = W - o1
        wx, wy = np.einsum("ij,ij->i", v, x1), np.einsum("ij,ij->i", v, y1)
        D = (wx**2 + wy**2 - a[1] ** 2 - L3**2) / (2 * a[1] * L3)
        reach = reach1 & (np.abs(D) <= 1.0 + POLICY.structure_tol)
        Dc = np.clip(D, -1.0, 1.0)
        # seen from the back the arm plane is mirrored: the same elbow takes the other sign
        for i2, sg in enumerate((1.0, -1.0) if i1 == 0 else (-1.0, 1.0)):
            if not any((b >> 1) & 3 == 2 * i1 + i2 for b in wanted):
                continue
            gam = sg * np.arccos(Dc)
            th3 = eps * (gam - psi)
            th2 = np.arctan2(wy, wx) - np.arctan2(L3 * np.sin(gam), a[1] + L3 * np.cos(gam))
            q13 = np.stack([th1[i1], th2, th3], 1) - off[:3]
            R3 = nominal.link_frames(q13)[0][3]  # rotation of DH frame 3
            M = np.swapaxes(R3, 1, 2) @ R6x  # Rz4 A4 Rz5 A5 Rz6
            m, nrow = M[:, :, 2], M[:, 2, :]
            c5 = -m[:, 2] * sa[3] * sa[4]
            s5abs = np.hypot(m[:, 0], m[:, 1])
            for i3, sg5 in enumerate((1.0, -1.0)):
                if 4 * i1 + 2 * i2 + i3 not in wanted:
                    continue
                s5 = sg5 * s5abs
                th5 = np.arctan2(s5, c5)
                th4 = np.arctan2(sa[4] * sg5 * m[:, 1], sa[4] * sg5 * m[:, 0])
                th6 = np.arctan2(-sa[3] * sg5 * nrow[:, 1], sa[3] * sg5 * nrow[:, 0])
                sing = s5abs < POLICY.wrist_singular_sin
                if np.any(sing):  # only q4 + q6 determined: hold q4 at its reference
                    t4 = (np.zeros(n) if q4_ref is None else np.asarray(q4_ref, float)) + off[3]
                    K = _rx(al[3]) @ _rz_batch(th5[sing]) @ _rx(al[4])
                    X = np.swapaxes(K, 1, 2) @ np.swapaxes(_rz_batch(t4[sing]), 1, 2) @ M[sing]
                    th4[sing] = t4[sing]
                    th6[sing] = np.arctan2(X[:, 1, 0], X[:, 0, 0])
                b = 4 * i1 + 2 * i2 + i3
                q[:, b] = _wrap(np.column_stack([q13, np.stack([th4, th5, th6], 1) - off[3:]]))
                ok[:, b] = reach
    return Branches(q, ok, W, robot)


def _rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _rz_batch(t):
    c, s = np.cos(t), np.sin(t)
    R = np.zeros((len(t), 3, 3))
    R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1], R[:, 2, 2] = c, -s, s, c, 1.0
    return R


#: the link frame vectors :func:`branch_index` reads (:meth:`Chain.frames` kinds)
BRANCH_KINDS = ("z", "o", "x")


def branch_index(robot: RobotModel, q: np.ndarray, frames: dict | None = None) -> np.ndarray:
    """Geometric branch index 0..7 of solutions ``q`` (..., 6) -> (...) int (module docstring).

    ``frames``: the link frames of finite solutions ``q`` (m, 6) when already computed
    (:meth:`Chain.frames` with at least :data:`BRANCH_KINDS`; no forward pass then)."""
    if frames is not None:
        return _branch_index(robot, q, frames)
    shape = q.shape[:-1]
    qq = np.nan_to_num(q.reshape(-1, 6))
    parts = chunks(len(qq))   # each solution on its own: chunks keep the link frames small
    if len(parts) > 1:
        return np.concatenate([_branch_index(robot, qq[s]) for s in parts]).reshape(shape)
    return _branch_index(robot, qq).reshape(shape)


def _branch_index(robot: RobotModel, qq: np.ndarray, fr: dict | None = None) -> np.ndarray:
    """:func:`branch_index` of (m, 6) finite solutions -> (m,) int; ``fr``, their link frames
    (:meth:`Chain.frames` with at least :data:`BRANCH_KINDS`) when already computed."""
    if fr is None:
        _, fr = Chain(robot).frames(qq, BRANCH_KINDS)
    o = fr["o"]  # origins of DH frames 0..5: points on the joint axes
    O4, O5 = o[4], o[5]  # end of the arm plane; where the J5 and J6 axes meet
    J2, J3 = o[1], o[2]
    front = np.einsum("ij,ij->j", O5 - o[0], fr["x"][0]) >= 0  # J1 faces O5
    # elbow side of the J2 -> O4 line, oriented by the J2 axis; mirrored when J1 faces away
    side = np.einsum("ij,ij->j", np.cross(J3 - J2, O4 - J2, axis=0), fr["z"][1])
    up = np.where(front, side, -side) >= 0
    # controller J5 wrapped to [-180, 180): the wrist's side is geometric, the same for J5 and
    # J5 -+ 360 deg (UR arms' J5 turns +-360)
    flip = _wrap(robot.to_controller(qq)[:, 4]) < 0
    return 4 * ~front + 2 * ~up + flip


def branch_labels(robot: RobotModel, q: np.ndarray) -> np.ndarray:
    """Geometric labels of solutions ``q`` (..., 6) -> (...) str (module docstring)."""
    return np.array(BRANCH_LABELS)[branch_index(robot, q)]


@dataclass
class IKResult:
    """Per-pose result of an IK solve (never one flag for a whole batch).

    Attributes
    ----------
    q
        (n, 6) model joints, rad.
    success
        (n,) bool: converged within both tolerances.
    position_error
        (n,) mm, |p_target - p(q)|.
    rotation_error
        (n,) rad, angle between target and reached orientation.
    iterations
        (n,) int, Newton steps taken.
    singular
        (n,) bool, near the wrist, elbow or shoulder singularity (:func:`singularity_flags`).
    within_limits
        (n,) bool, inside every joint and coupled limit.
    """

    q: np.ndarray
    success: np.ndarray
    position_error: np.ndarray
    rotation_error: np.ndarray
    iterations: np.ndarray
    singular: np.ndarray
    within_limits: np.ndarray


def refine(
    robot: RobotModel,
    meas_T_tool: np.ndarray,
    q0: np.ndarray,
    geometry: Geometry | None = None,
    *,
    tol_mm: float = POLICY.ik_tol_mm,
    tol_rad: float = POLICY.ik_tol_rad,
    max_iter: int = 30,
) -> IKResult:
    """Newton/LM refinement of seeds ``q0`` onto the model with ``geometry``.

    Parameters
    ----------
    meas_T_tool
        (n, 4, 4) target tool poses in the measurement (world) frame.
    q0
        (n, 6) seeds (model joints, rad): the closed form on the nominal arm, or the previous
        path point.
    geometry
        Deviations and frames of the model to solve on.
    tol_mm, tol_rad
        Convergence tolerances on the position and rotation error of each pose.

    Returns
    -------
    IKResult
    """
    chain = Chain(robot, geometry)
    T_t = np.asarray(meas_T_tool, dtype=float).reshape(-1, 4, 4)
    q = np.array(q0, dtype=float).reshape(-1, 6)
    if len(q) > REFINE_BLOCK:  # poses are independent: blocks keep the working set in cache
        parts = [_refine_block(chain, robot, T_t[s:s + REFINE_BLOCK], q[s:s + REFINE_BLOCK],
                               tol_mm, tol_rad, max_iter) for s in range(0, len(q), REFINE_BLOCK)]
        return IKResult(*(np.concatenate([getattr(r, f) for r in parts])
                          for f in IKResult.__dataclass_fields__))
    return _refine_block(chain, robot, T_t, q, tol_mm, tol_rad, max_iter)


#: poses per block of :func:`refine`
REFINE_BLOCK = 16384


def _refine_block(chain, robot, T_t, q, tol_mm, tol_rad, max_iter) -> IKResult:
    n = len(q)
    w = np.array([1.0, 1.0, 1.0, ROT_SCALE_MM, ROT_SCALE_MM, ROT_SCALE_MM])
    iters = np.zeros(n, int)
    perr, rerr = np.full(n, np.inf), np.full(n, np.inf)
    cost = np.full(n, np.inf)
    lam = np.zeros(n)  # 0: plain Newton; grows only where a step made things worse
    q_prev = q.copy()
    active = np.arange(n)
    for it in range(max_iter + 1):
        T, J = chain.joint_jacobian(q[active])
        e = pose_error(T_t[active], T)
        c = np.einsum("ij,ij->i", e * w, e * w)
        worse = ~(c <= cost[active])  # NaN counts as worse
        if np.any(worse):  # reject: back to the previous point, damp harder (rare)
            aw = active[worse]
            q[aw] = q_prev[aw]
            lam[aw] = np.maximum(lam[aw] * 10.0, 1e-9)
            Tw, J[worse] = chain.joint_jacobian(q[aw])
            e[worse] = pose_error(T_t[aw], Tw)
            c[worse] = cost[aw]
        good = active[~worse]
        lam[good] = np.where(lam[good] < 1e-8, 0.0, lam[good] * 0.1)
        cost[active] = c
        pe, re = np.linalg.norm(e[:, :3], axis=1), np.linalg.norm(e[:, 3:], axis=1)
        perr[active], rerr[active] = pe, re
        keep = ~((pe <= tol_mm) & (re <= tol_rad))
        if not keep.all():  # (no copies while every pose is still active)
            active, J, e = active[keep], J[keep], e[keep]
        if len(active) == 0 or it == max_iter:
            break
        damped = lam[active] > 0
        dq = np.zeros((len(active), 6))
        if not damped.any():  # the common case: exact Newton steps everywhere, no masks
            try:
                dq = np.linalg.solve(J, e[..., None])[..., 0]
                huge = ~(np.abs(dq).max(axis=1) < 1.0)
            except np.linalg.LinAlgError:
                huge = np.ones(len(active), bool)
            if huge.any():
                dq[huge] = 0.0
                lam[active[huge]] = 1e-6
                damped = huge
        elif np.any(~damped):  # exact Newton step; a huge step means a near-singular Jacobian
            try:
                dq[~damped] = np.linalg.solve(J[~damped], e[~damped][..., None])[..., 0]
                huge = ~damped & ~(np.abs(dq).max(axis=1) < 1.0)
            except np.linalg.LinAlgError:
                huge = ~damped
            lam_a = lam[active]
            lam_a[huge] = 1e-6
            lam[active] = lam_a
            damped |= huge
        if np.any(damped):  # Levenberg-Marquardt step on the scaled residual
            Jd = J[damped] * w[:, None]
            H = np.swapaxes(Jd, 1, 2) @ Jd
            mu = np.maximum(lam[active][damped], 1e-6) * np.trace(H, axis1=1, axis2=2) / 6
            H = H + mu[:, None, None] * np.eye(6)
            g = np.swapaxes(Jd, 1, 2) @ (e[damped] * w)[..., None]
            dq[damped] = np.linalg.solve(H, g)[..., 0]
        step = np.abs(dq).max(axis=1, keepdims=True)
        dq *= np.minimum(1.0, 0.5 / np.maximum(step, 1e-300))  # at most 0.5 rad per step
        q_prev[active] = q[active]
        q[active] += dq
        iters[active] += 1
    return IKResult(
        q=q,
        success=(perr <= tol_mm) & (rerr <= tol_rad),
        position_error=perr,
        rotation_error=rerr,
        iterations=iters,
        singular=singularity_flags(robot, q).any(axis=1),
        within_limits=robot.within_limits(q),
    )


def singularity_distance(robot: RobotModel, q: np.ndarray, wrist_centre=None) -> np.ndarray:
    """Distance of each pose from the three singularities of the spherical-wrist arm.

    Returns
    -------
    (..., 3) float for q (..., 6): wrist (rad, q5 through 0: the J4 and J6 axes parallel),
    elbow (rad, arm stretched or folded: O4 on the J2-J3 line) and shoulder (mm, O5 from the
    plane of the J1 and J2 axes: ``sqrt(r^2 - L^2)`` for O5 at ``r`` from the J1 axis and the
    lateral offset ``L`` of :func:`lateral_offset`; 0 for the FANUC arms, whose shoulder
    distance is ``r``). ``wrist_centre`` (O5, (..., 3)), when known
    (:attr:`Branches.wrist_centre`), saves a forward-kinematics pass. For the numeric family
    these are the same formulas, an estimate of the arm's singularities.
    """
    q = np.atleast_2d(q)
    off, d, a, al, _ = robot.dh
    wrist = np.abs(_wrap(q[..., 4] + off[4]))
    wrist = np.minimum(wrist, np.pi - wrist)
    eps = np.cos(al[1])
    psi = np.arctan2(-eps * np.sign(np.sin(al[2])) * d[3], a[2])
    gam = np.abs(_wrap(eps * (q[..., 2] + off[2]) + psi))
    elbow = np.minimum(gam, np.pi - gam)
    if wrist_centre is None:
        _, fr = Chain(robot).frames(np.nan_to_num(q.reshape(-1, 6)), ("z", "o"))
        wrist_centre = fr["o"][5].T.reshape(q.shape[:-1] + (3,))
    # distance from the plane of the J1 axis (the base z axis) and the J2 axis
    r2 = wrist_centre[..., 0] ** 2 + wrist_centre[..., 1] ** 2
    shoulder = np.broadcast_to(np.sqrt(np.maximum(r2 - lateral_offset(robot) ** 2, 0.0)),
                               wrist.shape)
    return np.stack([wrist, elbow, shoulder], axis=-1)


#: default singularity margins: wrist rad, elbow rad, shoulder mm
SINGULAR_MARGINS = (SINGULAR_Q5, SINGULAR_Q5, 50.0)


def singularity_flags(robot: RobotModel, q: np.ndarray, margins=SINGULAR_MARGINS) -> np.ndarray:
    """(n, 3) bool: within ``margins`` of the wrist / elbow / shoulder singularity."""
    return singularity_distance(robot, q) < np.asarray(margins, float)


def to_flange(robot: RobotModel, meas_T_tool: np.ndarray, geometry: Geometry | None = None):
    """DH frame-6 poses in the robot base for tool targets: ``base_T_dh6``, (n, 4, 4)."""
    g = geometry if geometry is not None else Geometry()
    tail = robot.flange @ g.tool_matrix
    T = np.asarray(meas_T_tool, float).reshape(-1, 4, 4)
    # stacked matmul, not one GEMM over (4n, 4) rows: a threaded BLAS makes that one 10x
    # slower on a loaded small machine
    return invert(g.base_matrix) @ T @ invert(tail)


def solve_branches(robot: RobotModel, meas_T_tool, geometry: Geometry | None = None,
                   branches=range(8)) -> Branches:
    """All branches for tool targets (:func:`nominal_branches`), on the nominal table but with
    the base and tool frames of ``geometry`` (refine them with :func:`refine` for a model with
    deviations)."""
    return nominal_branches(robot, to_flange(robot, meas_T_tool, geometry), branches=branches)


def ik(
    robot: RobotModel,
    meas_T_tool: np.ndarray,
    geometry: Geometry | None = None,
    *,
    branch: int | str = 0,
    q_seed: np.ndarray | None = None,
    **tolerances,
) -> IKResult:
    """IK of tool targets on the model with ``geometry``, in one branch.

    Parameters
    ----------
    branch
        Branch index 0..7 or label (``"front up noflip"``) of the closed-form seed.
    q_seed
        (n, 6) seeds instead of the closed form (e.g. a previous solution).
    """
    if q_seed is None:
        b = BRANCH_LABELS.index(branch) if isinstance(branch, str) else int(branch)
        br = solve_branches(robot, meas_T_tool, geometry, branches=[b])
        return refine(robot, meas_T_tool, br.q[:, b], geometry, **tolerances)
    return refine(robot, meas_T_tool, q_seed, geometry, **tolerances)


# ---- numerical IK --------------------------------------------------------------------------------
# Numerical IK of any 6R table: every branch, by multi-start and continuation.
#
# For a table without a closed form (:func:`ik_family` ``"numeric"``) the
# branches are the geometric labels of :func:`branch_index` (shoulder, elbow,
# wrist: the same meaning as for the closed forms). A batch of poses (a path, in order) is solved
# in two stages, each one batched Newton/LM solve (:func:`refine`) over many
# poses at once - no loop over points:
#
# 1. **multi-start** at anchor poses (every :data:`ANCHOR_EVERY`-th pose, first and last): the
#    same :data:`STARTS` seeds, drawn inside the joint limits from a fixed seed, are solved at
#    every anchor; the converged solutions are sorted into branches by their label;
# 2. **continuation**: every pose of a branch is solved from the solution of the nearest anchor
#    in that branch; a pose that does not converge into its branch is solved again from the
#    nearest pose (along the batch) that did, up to :data:`ROUNDS` times, the solved region
#    growing from the anchors along the path.
#
# A pose counts as reachable in a branch when Newton converged to 1e-9 mm / 1e-9 rad with the
# branch's label. Where it did not, ``q`` holds the last iterate (a seed, not a solution), like
# the stretched arm of the closed forms. Arms with more than eight solutions (a general 6R has up
# to 16) keep, per branch, the one found first at the anchor and followed along the path.

#: random starts solved at every anchor pose
STARTS = 48
#: one anchor pose every this many poses of a batch
ANCHOR_EVERY = 64
#: continuation rounds from solved neighbours
ROUNDS = 8
#: Newton/LM iterations per solve
MAX_ITER = 40


def _nearest(solved: np.ndarray) -> np.ndarray:
    """(n,) int: index of the nearest True entry of ``solved`` (n,) along the batch (-1: none)."""
    n = len(solved)
    idx = np.arange(n)
    if not solved.any():
        return np.full(n, -1)
    before = np.maximum.accumulate(np.where(solved, idx, -1))
    after = np.minimum.accumulate(np.where(solved, idx, n)[::-1])[::-1]
    use_after = (before < 0) | ((after < n) & (after - idx < idx - before))
    return np.where(use_after, after, before)


def numeric_branches(robot: RobotModel, base_T_flange: np.ndarray, branches=range(8),
                     seed: int = 0):
    """All wanted branches of DH frame-6 poses ``base_T_flange`` (n, 4, 4) on the nominal table.

    Returns
    -------
    q : (n, 8, 6) model joints (rad, wrapped); NaN for branches not asked for
    reachable : (n, 8) bool
    """
    T = np.asarray(base_T_flange, float).reshape(-1, 4, 4) @ robot.flange  # Chain(robot) targets
    n = len(T)
    wanted = np.array(sorted(set(int(b) for b in branches)), int)
    q = np.full((n, 8, 6), np.nan)
    ok = np.zeros((n, 8), bool)
    if n == 0 or len(wanted) == 0:
        return q, ok
    anchors = np.unique(np.linspace(0, n - 1, max(2, -(-n // ANCHOR_EVERY) + 1)).round().astype(int))
    q_anchor, found = _multistart(robot, T[anchors], seed)  # (A, 8, 6), (A, 8)
    B = len(wanted)
    solved = np.zeros((n, B), bool)
    q_b = np.zeros((n, B, 6))
    # first seeds: the nearest anchor that found the branch (any anchor's solution otherwise)
    fallback = q_anchor[found][0] if found.any() else np.zeros(6)
    for k, b in enumerate(wanted):  # (at most 8 branches)
        has = np.zeros(n, bool)
        has[anchors[found[:, b]]] = True
        near = _nearest(has)
        pos = np.searchsorted(anchors, np.maximum(near, 0))
        q_b[:, k] = np.where((near >= 0)[:, None], q_anchor[np.minimum(pos, len(anchors) - 1), b],
                             fallback)
    last = np.full((n, B), -2)
    pending = np.ones((n, B), bool)
    for _ in range(ROUNDS):
        todo = np.flatnonzero(pending.ravel())
        if len(todo) == 0:
            break
        i, k = np.divmod(todo, B)
        res = refine(robot, T[i], q_b[i, k], None, max_iter=MAX_ITER)
        q_b[i, k] = _wrap(res.q)  # labels (the wrist bit: the sign of J5) of wrapped joints
        good = res.success & (branch_index(robot, q_b[i, k]) == wanted[k])
        solved[i[good], k[good]] = True
        # seeds for the next round: the nearest solved pose of the same branch, where that is
        # a pose not tried before
        pending[:] = False
        for kk in range(B):
            fail = np.flatnonzero(~solved[:, kk])
            near = _nearest(solved[:, kk])[fail]
            new = (near >= 0) & (near != last[fail, kk])
            q_b[fail[new], kk] = q_b[near[new], kk]
            last[fail, kk] = near
            pending[fail[new], kk] = True
    q[:, wanted] = q_b
    ok[:, wanted] = solved
    return q, ok


def _multistart(robot: RobotModel, T: np.ndarray, seed: int):
    """Solutions of anchor poses ``T`` (A, 4, 4) from :data:`STARTS` seeds each.

    Returns (q (A, 8, 6) one solution per branch, found (A, 8) bool).
    """
    A = len(T)
    starts = robot.random_joints(STARTS, np.random.default_rng(seed))
    res = refine(robot, np.repeat(T, STARTS, axis=0), np.tile(starts, (A, 1)), None,
                 max_iter=MAX_ITER)
    qs = _wrap(res.q).reshape(A, STARTS, 6)
    lab = branch_index(robot, qs)
    hit = res.success.reshape(A, STARTS)[..., None] & (lab[..., None] == np.arange(8))  # (A, S, 8)
    first = np.argmax(hit, axis=1)  # (A, 8)
    q = np.take_along_axis(qs, first[..., None], axis=1)
    return q, hit.any(axis=1)
