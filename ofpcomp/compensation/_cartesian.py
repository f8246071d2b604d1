"""Cartesian programs of a compensation job: the poses, configurations and speeds to write, and
the proof of a Cartesian program read back.

A Cartesian program holds poses, and the controller turns them into joints with its NOMINAL
model. So the pose written for a compensated joint vector ``q`` is the one the nominal model
gives for it, in the program's frames::

    user_T_tcp = inv(base_T_user) @ FK_nominal(q) @ flange_T_tcp

with the configuration (branch, :func:`ofpcomp.model.branch_index`, and the turns of the
controller joints) that makes the controller's IK give back exactly ``q``
(:func:`ofpcomp.model.ik_config`). The identified (real) robot then runs ``q`` and puts its TCP
on the theoretical path.

Speeds
------
Between two points the controller moves its *nominal* TCP along the straight programmed segment
of length ``L_prog`` at the programmed speed ``v``: the move takes ``L_prog / v``. In that time
the real TCP covers the theoretical segment, of length ``L_theo`` (the compensated points lie on
the theoretical path). For the real TCP to move at the CAM feed ``f``::

    v_i = f_i * L_prog_i / L_theo_i

for the move that ends at point ``i``. Where the theoretical segment is shorter than
:data:`MIN_SEGMENT_MM` (a repeated point, a pure reorientation) the ratio is not a speed ratio
(its digits are those of the compensation residual) and ``v_i = f_i``; the read-back proof skips
those segments for the same reason. Rapid links and the first (approach) move are joint moves
at the rapid / feed speed unchanged. The time also assumes the controller reaches the
programmed speed and that orientation does not govern the move (KRL ``$VEL.ORI1``, RAPID
``v_ori`` high enough: the writers' part).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ofpcomp.base import InputError, SafetyError, chunks, invert, release_freed_memory
from ofpcomp.compensation._deviation import Deviation, deviation
from ofpcomp.compensation._limits import SPEED_UNITS_MM_S, WHOLE_SPEED_UNITS
from ofpcomp.model import (BRANCH_KINDS, Chain, ConfigIK, branch_index, ik_config, ik_config_chunks, pose_error,
                           refine)

#: mm: theoretical segments shorter than this keep the feed as programmed speed (module docstring)
MIN_SEGMENT_MM = 0.01


@dataclass
class CartesianTargets:
    """What a Cartesian program of a job writes.

    Attributes
    ----------
    user_T_tcp
        (n, 4, 4) the nominal TCP pose of the compensated joints in the user frame (mm).
    branch
        (n,) int 0..7, the geometric branch of each compensated joint vector.
    base_T_user, flange_T_tcp
        (4, 4) the cell's frames (mm).
    feed_mm_s
        (n,) the CAM feed (rapid speed on rapid links) of the move to each point.
    speed_mm_s
        (n,) programmed TCP speed of the move to each point (module docstring).
    """

    user_T_tcp: np.ndarray
    branch: np.ndarray
    base_T_user: np.ndarray
    flange_T_tcp: np.ndarray
    feed_mm_s: np.ndarray
    speed_mm_s: np.ndarray

    def spec_fields(self) -> dict:
        """The :class:`~ofpcomp.post.ProgramSpec` fields of a Cartesian program."""
        return dict(positions="cartesian", user_T_tcp=self.user_T_tcp, branch=self.branch,
                    base_T_user=self.base_T_user, flange_T_tcp=self.flange_T_tcp,
                    speed_mm_s=self.speed_mm_s)


def segment_lengths(p: np.ndarray) -> np.ndarray:
    """(n,) mm: length of the segment that ends at each point of positions ``p`` (n, 3); 0 for
    the first."""
    p = np.asarray(p, float)
    out = np.zeros(len(p))
    out[1:] = np.linalg.norm(np.diff(p, axis=0), axis=1)
    return out


def path_moves(rapid: np.ndarray | None, L_theo: np.ndarray) -> np.ndarray:
    """(n,) bool: the move to each point is a cutting segment along the path whose speed is a
    feed (not the approach, not a rapid link, not shorter than :data:`MIN_SEGMENT_MM`)."""
    n = len(L_theo)
    cut = np.ones(n, bool) if rapid is None else ~np.asarray(rapid, bool)
    cut[:1] = False
    return cut & (L_theo >= MIN_SEGMENT_MM)


def programmed_speeds(feed_mm_s: np.ndarray, p_prog: np.ndarray, p_theo: np.ndarray,
                      rapid: np.ndarray | None = None) -> np.ndarray:
    """(n,) mm/s: programmed speed of the move to each point so that the real TCP moves along
    the theoretical positions ``p_theo`` (n, 3) at ``feed_mm_s`` (n,) while the controller
    interpolates the programmed positions ``p_prog`` (n, 3) (module docstring)."""
    feed = np.asarray(feed_mm_s, float)
    L_theo, L_prog = segment_lengths(p_theo), segment_lengths(p_prog)
    scaled = path_moves(rapid, L_theo)
    ratio = np.ones(len(feed))
    ratio[scaled] = L_prog[scaled] / L_theo[scaled]
    return feed * ratio


def cartesian_targets(job, feed_mm_s: np.ndarray, max_tcp_speed_mm_s: float) -> CartesianTargets:
    """The Cartesian program of a :class:`~ofpcomp.compensation.CompensationJob`.

    ``feed_mm_s`` (n,) is the speed of every move (:func:`ofpcomp.compensation._pipeline.
    program_speeds`: the CAM feed, FEDRAT changes honoured, the rapid speed on rapid links).

    Raises
    ------
    InputError
        A programmed speed above ``max_tcp_speed_mm_s`` (the controller would be asked for it).
    """
    robot, cell, q = job.robot, job.cell, job.compensation.q
    base_T_user, flange_T_tcp = cell.base_T_user, cell.flange_T_tcp
    user_T_base, nominal = invert(base_T_user)[None], Chain(robot)
    user_T_tcp, branch = np.empty((len(q), 4, 4)), np.empty(len(q), np.int64)
    for s in chunks(len(q)):  # one forward pass gives the poses and the branches' link frames
        T, frames = nominal.frames(q[s], BRANCH_KINDS)
        user_T_tcp[s] = user_T_base @ T @ flange_T_tcp[None]
        branch[s] = branch_index(robot, q[s], frames)
        del T, frames
    rapid = None if job.path.kind is None else np.asarray(job.path.is_rapid, bool)
    p_theo = job.base_T_tcp[:, :3, 3]
    speed = programmed_speeds(feed_mm_s, user_T_tcp[:, :3, 3], p_theo, rapid)
    _refuse_too_fast(job, speed, feed_mm_s, max_tcp_speed_mm_s)
    return CartesianTargets(user_T_tcp, branch, base_T_user, flange_T_tcp,
                            np.asarray(feed_mm_s, float), speed)


def linear_move_speeds(job, feed_mm_s: np.ndarray, max_tcp_speed_mm_s: float) -> np.ndarray:
    """(n,) mm/s: programmed speeds of linear moves to the compensated joints of a joint-position
    program (FANUC ``L`` to joint-representation P[]), the rule of :func:`cartesian_targets`;
    the nominal TCP positions are computed chunk by chunk (no (n, 4, 4) pose arrays).

    Raises
    ------
    InputError
        A programmed speed above ``max_tcp_speed_mm_s``.
    """
    q, flange_T_tcp = job.compensation.q, job.cell.flange_T_tcp
    nominal = Chain(job.robot)
    p_prog = np.empty((len(q), 3))
    for s in chunks(len(q)):
        p_prog[s] = (nominal.fk(q[s]) @ flange_T_tcp)[:, :3, 3]
    rapid = None if job.path.kind is None else np.asarray(job.path.is_rapid, bool)
    speed = programmed_speeds(feed_mm_s, p_prog, job.base_T_tcp[:, :3, 3], rapid)
    _refuse_too_fast(job, speed, feed_mm_s, max_tcp_speed_mm_s)
    return speed


def _refuse_too_fast(job, speed: np.ndarray, feed_mm_s: np.ndarray, max_tcp_speed_mm_s: float):
    fast = ~(speed <= max_tcp_speed_mm_s)
    if fast.any():
        i = int(np.flatnonzero(fast)[0])
        raise InputError(f"point {i + 1}: the programmed speed {speed[i]:.6g} mm/s that gives "
                         f"the feed {feed_mm_s[i]:.6g} mm/s on the real robot is above the cell's "
                         f"max_tcp_speed_mm_s {max_tcp_speed_mm_s:g}", file=job.path.source)


# ---- the read-back proof ---------------------------------------------------------------------

#: largest relative error of the real TCP speed against the CAM feed on a cutting segment
SPEED_TOLERANCE = 0.01
#: points in a chunk of the read-back proof (at most; :data:`ofpcomp.base.CHUNK_POINTS` when
#: that is smaller): the forward kinematics' own chunk, so every chunk starts where a
#: whole-path pass starts one of its own (:mod:`ofpcomp.base._chunks`). The IK's branches, the
#: float32 step's Jacobians and the poses of a chunk take ~4 kB a point: ~200 MB in a chunk of
#: CHUNK_POINTS, on top of the read program and the results (``benchmarks/memory.py``), ~35 MB
#: in one of these; the same results for any chunk size
PROOF_POINTS = 8192
#: deg: a read-back joint further than this from the compensated one is another solution or turn
JOINT_TOLERANCE_DEG = 1.0


@dataclass
class CartesianProof:
    """A Cartesian program read back and run through the identified model.

    Attributes
    ----------
    joints_deg
        (n, 6) controller joints the controller's nominal IK gives for the positions read back
        (:func:`ofpcomp.model.ik_config`; joint rows as read).
    joint_error_deg
        (n,) largest |read-back - compensated| controller joint, deg.
    path
        Where the identified robot running ``joints_deg`` puts the TCP against the theoretical
        path (the compensation residual included).
    speed_ratio
        (n,) real TCP speed / CAM feed on every cutting segment (:func:`path_moves`); NaN on the
        approach, rapid links and segments under :data:`MIN_SEGMENT_MM`.
    frames
        Where the user and tool frames came from: ``"program"`` or ``"cell"`` each.
    """

    joints_deg: np.ndarray
    joint_error_deg: np.ndarray
    path: Deviation
    speed_ratio: np.ndarray
    frames: tuple[str, str]

    @property
    def speed_error_max(self) -> float:
        """Largest |real speed / feed - 1| over the cutting segments (0 without one)."""
        r = self.speed_ratio[np.isfinite(self.speed_ratio)]
        return float(np.abs(r - 1.0).max()) if len(r) else 0.0


def program_frames(read, base_T_user: np.ndarray, flange_T_tcp: np.ndarray):
    """(base_T_user, flange_T_tcp, (source, source)): the frames a read program defines itself
    (KRL ``$BASE``/``$TOOL``, RAPID wobjdata/tooldata), else the given ones (``"cell"``)."""
    uf = "program" if read.base_T_user is not None else "cell"
    ut = "program" if read.flange_T_tcp is not None else "cell"
    return (read.base_T_user if uf == "program" else base_T_user,
            read.flange_T_tcp if ut == "program" else flange_T_tcp, (uf, ut))


def program_positions(robot, read, base_T_user: np.ndarray, flange_T_tcp: np.ndarray,
                      user_T_tcp: np.ndarray | None = None):
    """Controller joints (n, 6) deg of every point of a read program: joint targets as read,
    Cartesian targets through the controller's nominal IK of their configuration
    (:func:`ofpcomp.model.ik_config`) in the frames given (:func:`program_frames` picks them).

    ``user_T_tcp`` (n, 4, 4) replaces the poses read. The flange poses are made chunk by chunk
    as the IK takes them (:func:`flange_poses`: no whole-path (n, 4, 4) copy).

    Returns (joints_deg (n, 6), ConfigIK of the Cartesian rows or None).
    """
    cart = np.asarray(read.cartesian, bool)
    if not cart.any():
        return np.array(read.joints_deg, float), None
    T = read.user_T_tcp if user_T_tcp is None else user_T_tcp
    rows = np.flatnonzero(cart)
    every = cart.all()   # a Cartesian program: the read arrays themselves, no copies
    window = None if read.joint_window_deg is None else (
        read.joint_window_deg if every else read.joint_window_deg[rows])
    branch = np.asarray(read.branch) if every else np.asarray(read.branch)[cart]
    res = ik_config(robot, flange_poses(T, rows, base_T_user, flange_T_tcp), branch, window)
    if every:   # every row the IK's (the read joints are NaN there): no second (n, 6) array
        return res.joints_deg, res
    J = np.array(read.joints_deg, float)
    J[cart] = res.joints_deg
    return J, res


def flange_poses(user_T_tcp: np.ndarray, rows: np.ndarray, base_T_user: np.ndarray,
                 flange_T_tcp: np.ndarray, poses=None):
    """``f(s)`` -> (m, 4, 4): the controller's flange poses ``base_T_user @ user_T_tcp[rows[s]]
    @ inv(flange_T_tcp)`` of a slice ``s`` of the rows ``rows`` (k,) (what
    :func:`ofpcomp.model.ik_config` takes chunk by chunk); ``poses`` (optional) turns the
    chunk of TCP poses (m, 4, 4) into the poses used (:func:`float32_poses`). ``rows`` None:
    every row (``user_T_tcp[s]``). Each point's products are those of the whole-path products,
    point by point; ``user_T_tcp`` is only indexed by rows (any object ``obj[rows]`` ->
    (m, 4, 4) does)."""
    tcp_T_flange = invert(flange_T_tcp)[None]

    def chunk(s: slice) -> np.ndarray:
        user = user_T_tcp[s if rows is None else rows[s]]
        user = user if poses is None else poses(user)
        return base_T_user[None] @ user @ tcp_T_flange

    return chunk


class _ChunkPoses:
    """:func:`flange_poses` of every row (``poses(s)``) and of their float32 poses
    (``poses.float32(s)``) with the chunk's TCP poses read taken once for both (a reader's
    row-indexable poses are made from the numbers read on each access)."""

    def __init__(self, user_T_tcp, base_T_user: np.ndarray, flange_T_tcp: np.ndarray):
        self.user_T_tcp, self.base_T_user = user_T_tcp, base_T_user
        self.tcp_T_flange = invert(flange_T_tcp)[None]
        self.rows, self.user = None, None

    def _user(self, s: slice) -> np.ndarray:
        if self.rows != (s.start, s.stop):
            self.rows, self.user = (s.start, s.stop), None
            self.user = self.user_T_tcp[s]
        return self.user

    def __call__(self, s: slice) -> np.ndarray:
        return self.base_T_user[None] @ self._user(s) @ self.tcp_T_flange

    def float32(self, s: slice) -> np.ndarray:
        return self.base_T_user[None] @ float32_poses(self._user(s)) @ self.tcp_T_flange


def float32_poses(T: np.ndarray) -> np.ndarray:
    """(n, 4, 4) poses as a 32-bit-float controller holds them: positions and rotation entries
    rounded to float32, the rotation made orthonormal again (an estimate for WPR, A B C and
    quaternion storage, which round 3 or 4 numbers instead of 9).

    The orthonormal rotation is the polar factor (the nearest rotation, ``U @ Vt`` of the SVD),
    by two Newton-Schulz steps ``X (3 I - X^T X) / 2``: from a rounding of ~6e-8 the first
    leaves ~1e-14, the second the last bits (closer to orthonormal than the SVD's own product;
    both agree to ~1e-14, ``tests/test_cartesian_krlrapid.py``)."""
    T32 = np.array(T, dtype=np.float32).astype(np.float64)
    X = T32[:, :3, :3]
    for _ in range(2):
        X = X @ (1.5 * np.eye(3) - 0.5 * (np.swapaxes(X, 1, 2) @ X))
    T32[:, :3, :3] = X
    return T32


#: mm / rad: :func:`float32_joints` refines the rows whose Newton-step remainder bound is above
FLOAT32_STEP_TOL_MM, FLOAT32_STEP_TOL_RAD = 1e-9, 1e-11


def float32_joints(robot, read, base_T_user: np.ndarray, flange_T_tcp: np.ndarray,
                   J: np.ndarray, res) -> np.ndarray:
    """(n, 6) deg: the controller joints of a read program's Cartesian poses as a 32-bit-float
    controller holds them (:func:`float32_poses`), from the joints ``J`` (n, 6) deg the
    controller's IK gave for the poses as read (:func:`program_positions`, ``res`` its
    ConfigIK, every Cartesian row solved); joint rows as in ``J``.

    The float32 pose is within ~1e-4 mm / 1e-7 rad of the pose read, so its solution in the
    same configuration is one Newton step ``dq = Jac(q)^-1 e`` from ``q`` on the nominal chain
    (the same branch and turns: a continuous solution moved by ~1e-7 rad). The step's remainder
    is at most ``R |dq|_1^2 / 2`` mm and ``|dq|_1^2 / 2`` rad (``R`` the chain's reach, which
    bounds every second derivative of the flange position); rows where that bound passes
    :data:`FLOAT32_STEP_TOL_MM` / :data:`FLOAT32_STEP_TOL_RAD` are refined on to 1e-12 mm
    (:func:`ofpcomp.model.refine`). ``tests/test_cartesian_krlrapid.py`` holds it to the full IK
    of the float32 poses on random poses of every bundled arm."""
    cart = np.flatnonzero(np.asarray(read.cartesian, bool))
    J32 = np.array(J, float)
    step = _Float32Step(robot, flange_poses(read.user_T_tcp, cart, base_T_user, flange_T_tcp,
                                            float32_poses))
    for s in chunks(len(cart)):
        J32[cart[s]] = step(s, res.q[s])[0]
    return J32


class _Float32Step:
    """``step(s, q)`` -> (J32 (m, 6) deg, the nominal flange poses at ``q`` (m, 4, 4)): the
    :func:`float32_joints` of the rows ``s`` of the float32 flange poses ``pose(s)`` from their
    IK joints ``q`` (m, 6) model rad (the poses at ``q`` come with the Newton step's Jacobian:
    the read-back's nominal TCP, no second forward pass)."""

    def __init__(self, robot, pose):
        self.robot, self.pose, self.nominal = robot, pose, Chain(robot)
        self.reach = (np.abs(robot.dh[1]).sum() + np.abs(robot.dh[2]).sum()
                      + np.linalg.norm(robot.flange[:3, 3]))

    def __call__(self, s: slice, q: np.ndarray):
        robot, target = self.robot, self.pose(s)
        T, jac = self.nominal.joint_jacobian(q)
        dq = np.linalg.solve(jac, pose_error(target, T)[..., None])[..., 0]
        del jac
        q = q + dq
        step = np.abs(dq).sum(axis=1) ** 2 / 2
        far = ~((self.reach * step <= FLOAT32_STEP_TOL_MM) & (step <= FLOAT32_STEP_TOL_RAD))
        if far.any():
            q[far] = refine(robot, target[far], q[far], None, tol_mm=1e-12, tol_rad=1e-14,
                            max_iter=5).q
        return np.rad2deg(robot.to_controller(q)), T


def prove_cartesian(job, read, feed_mm_s: np.ndarray, fk_real, judged: np.ndarray | None = None):
    """Read-back proof of a Cartesian program (:data:`SPEED_TOLERANCE`, the rounding tolerance
    of the pipeline is judged by the caller on the returned deviations).

    ``fk_real(q)`` (n, 6) -> (n, 4, 4) is the identified robot (its sag included); ``judged``
    (n,) bool, the moves whose speed is judged (default all; :func:`check_speed`).

    Returns (joints_deg (n, 6), joints_deg as a 32-bit controller holds the poses,
    CartesianProof). :func:`read_back_cartesian` is the same proof with the rounding measured
    in the same pass and no whole-path float32 joints (what the pipeline runs).

    Raises
    ------
    SafetyError
        A position the controller's IK refuses in its written configuration, a solution other
        than the compensated one, or a real TCP speed off the feed by more than 1 %.
    """
    run = _ProofRun(job, read, fk_real, keep_float32=True)
    proof = run.prove(feed_mm_s, judged)
    return proof.joints_deg, run.J32, proof


def read_back_cartesian(job, read, feed_mm_s: np.ndarray, judged: np.ndarray | None = None):
    """(CartesianProof, rounding, rounding_float32): :func:`prove_cartesian` through the job's
    identified robot (:meth:`~ofpcomp.compensation.CompensationJob.fk_real`) and, in the same
    pass, the :class:`~ofpcomp.compensation.CheckedProgram` roundings: where the identified
    chain (``Chain(robot, identified)``, no sag) puts the TCP at the joints read back and at
    their float32 ones against the solved joints (the bytes of
    :func:`~ofpcomp.compensation._deviation.fk_deviations` of them, ``tests/test_cartesian_stream.py``).

    One chunk at a time (:func:`ofpcomp.base.chunks`): the IK of the poses read, the float32
    step, the real path, the speeds and the roundings, so the whole-path arrays are the
    results alone (no pose, float32-joint or position arrays of the whole path); the
    identified poses at the joints read serve both the real path and the rounding when the
    real robot is the identified chain (no compliance, no residual model). Raises as
    :func:`prove_cartesian`."""
    chain = Chain(job.robot, job.identified)
    same = job.compliance is None and job.residual is None
    run = _ProofRun(job, read, job.fk_real, rounding=chain, real_is_chain=same)
    proof = run.prove(feed_mm_s, judged)
    return proof, run.rounding, run.rounding32


class _ProofRun:
    """The read-back proof of one program, chunk by chunk (:func:`read_back_cartesian`).

    ``rounding``: the chain the roundings are measured through (None: none); ``real_is_chain``
    ``fk_real`` is that chain's forward kinematics (its poses reused); ``keep_float32`` keep
    the (n, 6) float32 joints (``J32``)."""

    def __init__(self, job, read, fk_real, rounding=None, real_is_chain: bool = False,
                 keep_float32: bool = False):
        self.job, self.read, self.fk_real = job, read, fk_real
        self.chain, self.real_is_chain, self.keep_float32 = rounding, real_is_chain, keep_float32
        self.where = read.files[0] if read.files else None
        self.base_T_user, self.flange_T_tcp, self.frames = program_frames(
            read, job.cell.base_T_user, job.cell.flange_T_tcp)
        self.J32 = self.rounding = self.rounding32 = None

    def prove(self, feed_mm_s: np.ndarray, judged):
        job, read, robot = self.job, self.read, self.job.robot
        n = len(read.cartesian)
        J, code = np.empty((n, 6)), np.zeros(n, np.int8)
        jerr, ratio = np.empty(n), np.full(n, np.nan)
        path = Deviation.empty(n)
        if self.chain is not None:
            self.rounding, self.rounding32 = Deviation.empty(n), Deviation.empty(n)
        if self.keep_float32:
            self.J32 = np.empty((n, 6))
        cut, off = _cutting(job), np.zeros(n, bool)
        judge = np.ones(n, bool) if judged is None else np.asarray(judged, bool)
        feed = np.asarray(feed_mm_s, float)
        last = None  # the nominal and real TCP of the chunk before's last point
        for s, code_s, J_s, float32 in self._joints(n):
            code[s], J[s] = code_s, J_s
            if (code != 0).any():  # refused: the IK of the rest only, to name every point
                continue
            J32_s, T_nom = float32()
            if self.keep_float32:
                self.J32[s] = J32_s
            jerr[s] = np.abs(J_s - np.rad2deg(robot.to_controller(job.compensation.q[s]))).max(
                axis=1)
            q = robot.from_controller(np.deg2rad(J_s))
            T_real = self.fk_real(q)
            axes = job.axes_base(s)   # no whole-path (n, 3) copy
            path.put(s, deviation(job.base_T_tcp[s], T_real, axes))
            # the segments' lengths (segment_lengths), the chunk before's last point carried
            p = np.stack([(T_nom @ self.flange_T_tcp)[:, :3, 3], T_real[:, :3, 3]])
            ext = p if last is None else np.concatenate([last, p], axis=1)
            L_prog, L_real = np.zeros((2, len(J_s)))
            L = np.linalg.norm(np.diff(ext, axis=1), axis=2)
            L_prog[len(J_s) - L.shape[1]:], L_real[len(J_s) - L.shape[1]:] = L
            last = p[:, -1:]
            c, (v, step) = cut[s], _read_speeds(read, s)
            ratio[s][c] = v[c] * L_real[c] / L_prog[c] / feed[s][c]   # as speed_ratio
            off[s] = _speed_off(ratio[s], feed[s], v, step, judge[s] & c)  # as check_speed
            if self.chain is not None:
                self._round(s, q, T_real, J32_s, axes)
            del T_real, T_nom, q, J32_s, axes
        release_freed_memory()  # the chunks' temporaries (ofpcomp.base.release_freed_memory)
        if (code != 0).any():
            raise SafetyError("the controller's IK of the written positions in their written "
                              f"configuration refuses {ConfigIK(J, J, code, code).refused()}",
                              file=self.where)
        if not (jerr <= JOINT_TOLERANCE_DEG).all():
            i = int(np.argmax(~(jerr <= JOINT_TOLERANCE_DEG)))
            J_comp = np.rad2deg(robot.to_controller(job.compensation.q[i:i + 1]))[0]
            raise SafetyError(f"point {i + 1}: the controller's IK of the written position gives "
                              f"joints {_fmt(J[i])} deg, not the compensated {_fmt(J_comp)} deg "
                              "(another solution or turn)", file=self.where)
        ratio[~judge] = np.nan
        _refuse_speed(read, off, ratio, feed)
        return CartesianProof(J, jerr, path, ratio, self.frames)

    def _round(self, s: slice, q: np.ndarray, T_real: np.ndarray, J32_s: np.ndarray, axes):
        """The roundings of the points ``s``: the identified TCP at the joints read (model
        ``q``; ``T_real`` when that is the chain's) and at the float32 ones against the
        solved joints' (the arithmetic of fk_deviations)."""
        robot, chain = self.job.robot, self.chain
        T_solved = chain.fk(self.job.compensation.q[s])
        T_read = T_real if self.real_is_chain else chain.fk(q)
        self.rounding.put(s, deviation(T_solved, T_read, axes))
        del T_read
        q32 = robot.from_controller(np.deg2rad(np.asarray(J32_s, np.float64)))
        self.rounding32.put(s, deviation(T_solved, chain.fk(q32), axes))

    def _joints(self, n: int):
        """Yields ``(s, IK status (m,) int8, J (m, 6) deg, float32)`` for the slices ``s`` of
        the points in order, ``float32()`` -> (J32 (m, 6) deg, the nominal flange poses at the
        joints (m, 4, 4)). An all-Cartesian program is solved chunk by chunk
        (:func:`ofpcomp.model.ik_config_chunks`, the float32 step on each chunk's joints); a
        program with joint targets is solved whole first (:func:`program_positions`,
        :func:`float32_joints`)."""
        robot, read = self.job.robot, self.read
        cart = np.asarray(read.cartesian, bool)
        if cart.all():
            poses = _ChunkPoses(read.user_T_tcp, self.base_T_user, self.flange_T_tcp)
            parts = ik_config_chunks(robot, poses, np.asarray(read.branch),
                                     read.joint_window_deg, most=PROOF_POINTS)
            step = _Float32Step(robot, poses.float32)
            for s, part in parts:
                yield s, part.code, part.joints_deg, lambda s=s, q=part.q: step(s, q)
            return
        J, res = program_positions(robot, read, self.base_T_user, self.flange_T_tcp)
        release_freed_memory()  # the IK's chunk temporaries
        code = np.zeros(n, np.int8)
        if res is not None:
            code[cart] = res.code
        ok = res is None or res.ok.all()
        J32 = J if res is None or not ok else float32_joints(
            robot, read, self.base_T_user, self.flange_T_tcp, J, res)
        del res
        nominal = Chain(robot)
        for s in chunks(n, most=PROOF_POINTS):
            yield s, code[s], J[s], lambda s=s: (
                J32[s], nominal.fk(robot.from_controller(np.deg2rad(J[s]))))


def check_speed(job, read, ratio: np.ndarray, feed_mm_s: np.ndarray, judged: np.ndarray) -> None:
    """Refuse a program whose real TCP speed ``ratio`` (n,) (:func:`real_speed_ratio`) is off
    the CAM feed by more than :data:`SPEED_TOLERANCE` on a cutting segment among ``judged``
    (n,) bool (the moves whose programmed speed is a TCP speed on a straight line).

    A speed written in whole units (:data:`~ofpcomp.compensation._limits.WHOLE_SPEED_UNITS`,
    FANUC) may be off by half a unit more: at 8 mm/s neither 1 mm/sec nor 1 cm/min steps hold
    a 1 % correction, and the writer names such points in its warnings. The figure reported
    (``speed_error_max``) is the real error, that slack included.

    Raises
    ------
    SafetyError
        Naming the first point off, the speed read back and how many segments are off.
    """
    cut = judged & _cutting(job)
    v_read, step = read_speeds_mm_s(read)
    _refuse_speed(read, _speed_off(ratio, feed_mm_s, v_read, step, cut), ratio, feed_mm_s)


def _speed_off(ratio: np.ndarray, feed_mm_s: np.ndarray, v_read: np.ndarray, step: np.ndarray,
               cut: np.ndarray) -> np.ndarray:
    """(m,) bool: the moves among ``cut`` whose speed ratio is off (:func:`check_speed`; any
    rows, each on its own)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        slack = np.where(step > 0, 0.5 * step / v_read, 0.0)
    return cut & ~(np.abs(ratio - 1.0) <= SPEED_TOLERANCE + slack)


def _refuse_speed(read, off: np.ndarray, ratio: np.ndarray, feed_mm_s: np.ndarray) -> None:
    """:func:`check_speed`'s refusal of the moves ``off`` (n,) bool, if any."""
    if off.any():
        i = int(np.flatnonzero(off)[0])
        v = ratio[i] * float(feed_mm_s[i])
        got = "no TCP speed" if not np.isfinite(v) else f"{v:.6g} mm/s"
        raise SafetyError(f"point {i + 1}: the real TCP would move at {got} where the CAM feed "
                          f"is {feed_mm_s[i]:.6g} mm/s (speed read back {read.speed[i]:g} "
                          f"{read.speed_unit[i]}; {int(off.sum())} segments beyond "
                          f"{SPEED_TOLERANCE:.0%})", file=read.files[0] if read.files else None)


def read_speeds_mm_s(read) -> tuple[np.ndarray, np.ndarray]:
    """``(speed (n,), step (n,))`` in mm/s of a program read back: its speeds in their units
    (:data:`~ofpcomp.compensation._limits.SPEED_UNITS_MM_S`; NaN where not a TCP speed) and
    the finest step the unit holds (:data:`~ofpcomp.compensation._limits.WHOLE_SPEED_UNITS`;
    0 where the value has decimals). The units are looked up chunk by chunk (no whole-path
    sorted copy of the unit strings)."""
    n = len(read.speed)
    speed, step = np.empty(n), np.empty(n)
    for s in chunks(n):
        speed[s], step[s] = _read_speeds(read, s)
    return speed, step


def _read_speeds(read, s: slice) -> tuple[np.ndarray, np.ndarray]:
    """:func:`read_speeds_mm_s` of the rows ``s``."""
    names, inverse = np.unique(np.asarray(np.asarray(read.speed_unit)[s], dtype=str),
                               return_inverse=True)
    f = np.array([SPEED_UNITS_MM_S.get(u, np.nan) for u in names])[inverse].reshape(-1)
    whole = np.array([u in WHOLE_SPEED_UNITS for u in names], bool)[inverse].reshape(-1)
    return np.asarray(read.speed[s], float) * f, np.where(whole, f, 0.0)


def _cutting(job) -> np.ndarray:
    """(n,) bool, the cutting segments of the job's theoretical path (:func:`path_moves`)."""
    return path_moves(None if job.path.kind is None else job.path.is_rapid,
                      segment_lengths(job.base_T_tcp[:, :3, 3]))


def real_speed_ratio(job, read, q: np.ndarray, T_real: np.ndarray, flange_T_tcp: np.ndarray,
                     feed_mm_s: np.ndarray) -> np.ndarray:
    """(n,) real TCP speed / CAM feed on every cutting segment of a program read back (NaN
    elsewhere, and where the move carries no TCP speed: a joint move's %).

    The controller moves its nominal TCP (``flange_T_tcp`` on the nominal robot at the model
    joints ``q`` (n, 6) it computed) along the segment at the speed read (in its unit,
    :data:`~ofpcomp.compensation._limits.SPEED_UNITS_MM_S`); the identified robot's TCP
    ``T_real`` (n, 4, 4) covers its own segment in that time."""
    p_prog = (Chain(job.robot).fk(q) @ flange_T_tcp)[:, :3, 3]  # the controller's nominal TCP
    return speed_ratio(job, read, p_prog, T_real[:, :3, 3], feed_mm_s)


def speed_ratio(job, read, p_prog: np.ndarray, p_real: np.ndarray,
                feed_mm_s: np.ndarray) -> np.ndarray:
    """(n,) real TCP speed / CAM feed (:func:`real_speed_ratio`) from the controller's nominal
    TCP positions ``p_prog`` (n, 3) and the identified robot's ``p_real`` (n, 3)."""
    v = read_speeds_mm_s(read)[0]
    cut = _cutting(job)
    ratio = np.full(len(p_prog), np.nan)
    ratio[cut] = (v[cut] * segment_lengths(p_real)[cut] / segment_lengths(p_prog)[cut]
                  / np.asarray(feed_mm_s, float)[cut])
    return ratio


def _fmt(v) -> str:
    return ", ".join(f"{x:.4f}" for x in v)
