"""The controller's own IK of a Cartesian program point: pose + written configuration -> joints.

A Cartesian robot program (FANUC ``P[]`` in XYZWPR with ``CONFIG``, KUKA ``E6POS`` with ``S``
and ``T``, ABB ``robtarget`` with ``confdata``) does not hold joints: the controller turns each
pose into joints with its NOMINAL model, choosing the solution that the written configuration
names. That configuration has two parts, and :func:`ik_config` takes both:

* the **branch** (which of the up to eight solutions: shoulder front/back, elbow up/down, wrist
  noflip/flip; :func:`ofpcomp.model.branch_index` ``4*back + 2*down + flip``), written as FANUC
  ``F/N U/D T/B``, KUKA's ``S`` bits, ABB's ``cfx``; ``-1`` where the program gives none (a KRL
  ``LIN`` without ``S``): the controller keeps the configuration it is in, so the branch of the
  point before is kept;
* the **turns** of the axes (which multiple of 360 deg): a *joint window* ``[lo, hi)`` in
  controller degrees per axis, NaN where the program leaves the axis free - FANUC turn number
  ``t`` of axis k: ``[-180 + 360 t, 180 + 360 t)``; KUKA ``T`` bit k: ``[-inf, 0)`` if set else
  ``[0, inf)``; ABB ``cf1/cf4/cf6``: quadrant ``[90 cf, 90 cf + 90)`` (each post-processor cites
  its source). A free axis takes the turn inside the limits nearest to the same axis of the
  point before (a controller moves the joint continuously; the start position ``start_deg``
  before the first point, else the value in (-180, 180]); an axis whose range is below 360 deg
  has one turn inside its limits anyway.

Nothing is silently replaced: a point whose pose has no solution in its branch, no turn inside
its window, or whose joints fall outside the robot's limits is *refused* (its status names which)
- a controller that found another solution would move another way than the program says.

Where a window and the limits leave more than one turn (an axis with more than 360 deg of range,
free or in a half-open KUKA window), the turn nearest to the continuous path from the last point
whose turn was pinned (one turn in window and limits) is taken: pinned points do not depend on
the order of the points, the others follow the path like the controller does. A controller that
would have to leave its limits to continue is then shown a whole-turn jump of that axis, which
the joint checks (``check``, the read-back proof) catch; no turn inside the limits at all is
refused.

A turn is added in controller space: controller axis k turned by 360 deg is the same pose only
when the joint map sends it to whole turns of model joints (``inv(M) e_k`` integer: every bundled
arm, the FANUC J2/J3 coupling included); other axes are not turned.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ofpcomp.base import POLICY, chunks
from ofpcomp.model._ik import (BRANCH_KINDS, branch_index, ik_family, nominal_branches,
                               refine)
from ofpcomp.model._kinematics import Chain, pose_error
from ofpcomp.model._robot import RobotModel

#: status of a point (:attr:`ConfigIK.status`)
CONFIG_STATUS = {
    "ok": "solved",
    "no-config": "no configuration written and no point before it to keep one from",
    "unreachable": "the pose has no solution in the configuration written",
    "singular": "the pose is at the wrist singularity: axes 4 and 6 are not determined",
    "window": "no turn of an axis falls in the turn the configuration writes",
    "limits": "the joints of the configuration written are outside the robot's limits",
}
#: whole turns tried on each side of the wrapped controller value (limits of 6R arms stay
#: within +-4 turns)
TURNS = np.arange(-4, 5)


@dataclass
class ConfigIK:
    """Joints the controller's nominal IK gives for Cartesian points in a written configuration.

    Attributes
    ----------
    joints_deg
        (n, 6) controller joints, degrees; NaN rows where refused.
    q
        (n, 6) model joints, rad; NaN rows where refused.
    branch
        (n,) int, the branch used (the written one, or kept from the point before); -1 where
        none could be given.
    code
        (n,) int8, the index of each point's status in :data:`CONFIG_STATUS` (0: ``"ok"``;
        one byte a point where the strings take 44).
    """

    joints_deg: np.ndarray
    q: np.ndarray
    branch: np.ndarray
    code: np.ndarray

    @property
    def status(self) -> np.ndarray:
        """(n,) str, a key of :data:`CONFIG_STATUS` (``"ok"`` where solved)."""
        return np.array(list(CONFIG_STATUS))[self.code]

    @property
    def ok(self) -> np.ndarray:
        """(n,) bool: solved."""
        return self.code == 0

    def refused(self) -> str:
        """One line naming the refused points (1-based) by reason; "" when all are solved."""
        parts = []
        for c, (key, text) in enumerate(CONFIG_STATUS.items()):
            idx = np.flatnonzero(self.code == c)
            if key == "ok" or not len(idx):
                continue
            more = f" and {len(idx) - 5} more" if len(idx) > 5 else ""
            parts.append(f"points {', '.join(str(i + 1) for i in idx[:5])}{more}: {text}")
        return "; ".join(parts)


def _turnable(robot: RobotModel) -> np.ndarray:
    """(6,) bool: a 360 deg turn of controller axis k is whole turns of model joints."""
    col = np.linalg.inv(robot.joint_map)
    return np.all(np.abs(col - np.round(col)) < 1e-12, axis=0)


def _resolve_branch(robot: RobotModel, branch: np.ndarray, start_deg) -> np.ndarray:
    """(n,) int: ``branch`` with every -1 replaced by the branch before it (the start's for
    leading ones, -1 without a start)."""
    n = len(branch)
    idx = np.maximum.accumulate(np.where(branch >= 0, np.arange(n), -1))
    first = -1
    if start_deg is not None:
        first = int(branch_index(robot, robot.from_controller(np.deg2rad(start_deg))[None])[0])
    return np.where(idx >= 0, branch[np.maximum(idx, 0)], first)


def _pick(robot: RobotModel, T: np.ndarray, b: np.ndarray):
    """(q (n, 6) model rad, found (n,) bool): the nominal solution of DH frame-6 poses ``T``
    whose geometric label (:func:`branch_index`) is ``b`` (n,), the formula's branch ``b`` first.

    A closed form solves the formula's branch that carries the label ``b`` on this arm
    (``b ^`` :func:`formula_mask`) of every point first; only the points whose solution there
    does not carry the label ``b`` get all eight (:func:`_pick_all`, which prefers the same
    column), which gives the same joints as solving all eight everywhere (each branch of each
    pose is computed on its own) at the cost of one or two branches. One forward pass over the
    solutions gives both their labels and their residual (:func:`_polish`)."""
    if ik_family(robot) == "numeric":
        return _pick_all(robot, T, b)
    n = len(T)
    bb = np.maximum(b, 0) ^ formula_mask(robot)
    want = sorted(set(bb.tolist()))
    br = nominal_branches(robot, T, branches=want)
    rows = np.arange(n)
    q = np.nan_to_num(br.q[rows, bb])
    own = br.reachable[rows, bb] & (b >= 0)
    del br
    T_own, fr = Chain(robot).frames(q[own], BRANCH_KINDS)
    label = branch_index(robot, q[own], fr)
    del fr
    mine = label == b[own]
    own[own] = mine
    found = own.copy()
    other = np.flatnonzero(~own)
    if len(other):
        q[other], found[other] = _pick_all(robot, T[other], b[other], polish=False)
    reached = np.empty((n, 4, 4))
    reached[own] = T_own[mine]
    del T_own
    if len(other):
        got = other[found[other]]
        reached[got] = Chain(robot).fk(q[got])
    _polish(robot, T, b, q, found, reached[found])
    return q, found


def formula_mask(robot: RobotModel) -> int:
    """The bits (0..7) by which a closed form's branch index differs from the geometric label
    of its solution on this arm: formula branch ``k`` carries the label ``k ^ mask``.

    The formula's bits are its sign choices, the labels geometric (:func:`branch_index`); on
    the bundled FANUC arms and the UR10 they agree (0), on the KUKA KR 120 and the ABB IRB
    6640, whose J5 runs against the formula's, the wrist bit is the other way (1) - measured
    on 20,000 random joint vectors of each arm, one mask everywhere off the singular
    boundaries. Found here from the solutions of seeded probe joints well inside the limits
    (the most common difference); a pose where it does not hold still gets its solution, from
    all eight branches, so the mask decides only which branch is tried first."""
    key = (robot.name, robot.dh.tobytes(), robot.joint_map.tobytes(), robot.flange.tobytes())
    if key not in _MASKS:
        rng = np.random.default_rng(0)
        mid, half = (robot.lower + robot.upper) / 2, (robot.upper - robot.lower) / 2
        q = mid + 0.8 * half * rng.uniform(-1.0, 1.0, (64, 6))
        T = Chain(robot).fk(q) @ np.linalg.inv(robot.flange)
        br = nominal_branches(robot, T)
        label = branch_index(robot, np.nan_to_num(br.q))
        diff = (np.arange(8)[None] ^ label)[br.reachable]
        _MASKS[key] = int(np.bincount(diff, minlength=8).argmax()) if len(diff) else 0
    return _MASKS[key]


_MASKS: dict = {}


def _pick_all(robot: RobotModel, T: np.ndarray, b: np.ndarray, polish: bool = True):
    """:func:`_pick` from all eight branches of every pose (the numeric family: the wanted
    ones, whose branches are the labels); ``polish`` False leaves out :func:`_polish`."""
    n = len(T)
    want = sorted(set(b[b >= 0].tolist()))
    # the closed forms' sign bits need not be the geometric labels (KUKA's J5 runs against the
    # formula's): all eight, at the cost of one; the numeric family's branches are the labels
    br = nominal_branches(robot, T, branches=want if ik_family(robot) == "numeric" else range(8))
    q = np.nan_to_num(br.q)
    label = branch_index(robot, q)  # (n, 8)
    match = br.reachable & (label == b[:, None]) & (b[:, None] >= 0)
    bb = np.maximum(b, 0) ^ (formula_mask(robot) if ik_family(robot) != "numeric" else 0)
    own = match[np.arange(n), bb]
    col = np.where(own, bb, np.argmax(match, axis=1))
    found = match.any(axis=1)
    q = q[np.arange(n), col]
    if polish:
        _polish(robot, T, b, q, found)
    return q, found


#: :func:`_polish` tolerances: mm and rad of the nominal flange pose
POLISH_TOL_MM, POLISH_TOL_RAD = 1e-12, 1e-14


def _polish(robot: RobotModel, T: np.ndarray, b: np.ndarray, q: np.ndarray,
            found: np.ndarray, reached: np.ndarray | None = None) -> None:
    """Newton on the nominal chain to float precision, in place on the ``found`` rows of ``q``
    (n, 6) (the numeric family stops at 1e-9 mm / 1e-9 rad, the closed forms lose digits near
    their boundaries); steps that do not improve are rejected, so the branch stays.

    ``reached`` (k, 4, 4), the nominal flange poses of the ``found`` rows when already known.
    Rows already within :data:`POLISH_TOL_MM` / :data:`POLISH_TOL_RAD` are left as they are
    (:func:`~ofpcomp.model.refine` would stop there before its first step: the same test on
    the same forward pass), so only the others are refined and labelled again."""
    idx = np.flatnonzero(found)
    if not len(idx):
        return
    target = T[idx] @ robot.flange
    if reached is None:
        reached = Chain(robot).fk(q[idx])
    e = pose_error(target, reached)
    done = ((np.linalg.norm(e[:, :3], axis=1) <= POLISH_TOL_MM)
            & (np.linalg.norm(e[:, 3:], axis=1) <= POLISH_TOL_RAD))
    idx, target = idx[~done], target[~done]
    if len(idx):
        res = refine(robot, target, q[idx], None, tol_mm=POLISH_TOL_MM, tol_rad=POLISH_TOL_RAD,
                     max_iter=3)
        keep = branch_index(robot, res.q) == b[idx]
        q[idx[keep]] = res.q[keep]


class _Unwrap:
    """``np.unwrap(p, axis=0)`` of rows (n, 6) given chunk by chunk, in order: each call
    returns the unwrapped rows of its chunk, the same bits as one whole-path ``np.unwrap`` (its
    arithmetic, the running sum of the corrections carried from chunk to chunk)."""

    def __init__(self) -> None:
        self.last: np.ndarray | None = None     # (1, 6) the previous chunk's last row
        self.carry: np.ndarray | None = None    # (1, 6) the corrections summed so far

    def __call__(self, p: np.ndarray) -> np.ndarray:
        period = 2 * np.pi                      # np.unwrap's defaults and its steps
        high = period / 2
        low = -high
        ext = p if self.last is None else np.concatenate([self.last, p])
        dd = np.diff(ext, axis=0)
        ddmod = np.mod(dd - low, period) + low
        np.copyto(ddmod, high, where=(ddmod == low) & (dd > 0))
        ph = ddmod - dd
        np.copyto(ph, 0, where=abs(dd) < high)
        if self.carry is None:
            cs = ph.cumsum(axis=0)
            up = np.array(p, copy=True)
            up[len(p) - len(cs):] = p[len(p) - len(cs):] + cs
        else:
            cs = np.concatenate([self.carry, ph]).cumsum(axis=0)[1:]
            up = p + cs
        if len(cs):
            self.carry = cs[-1:]
        self.last = p[-1:]
        return up


class _Candidates:
    """The whole-turn candidates of a chunk of controller joints ``Jw`` (m, 6) rad, wrapped
    where turns are free: ``cand`` (m, 6, K) rad, ``in_win`` / ``in_lim`` (m, 6, K) bool inside
    the windows ``W`` (m, 6, 2) deg (None: free) and the limits, ``usable`` both, ``fixed``
    (m, 6) bool the axes a window constrains, ``pinned`` (m, 6) bool those left exactly one
    turn."""

    def __init__(self, robot: RobotModel, turn: np.ndarray, Jw: np.ndarray, W, margin: float):
        self.cand = Jw[..., None] + 2 * np.pi * np.where(turn[:, None], TURNS, 0)[None]
        if W is None:
            self.in_win = np.ones(self.cand.shape, bool)
            self.fixed = np.zeros(Jw.shape, bool)
        else:
            cdeg = np.rad2deg(self.cand)
            lo, hi = W[..., 0:1], W[..., 1:2]
            self.in_win = ~(cdeg < lo) & ~(cdeg >= hi)  # NaN bounds compare False: free
            self.fixed = np.isfinite(W).any(axis=2)
        self.in_lim = ((self.cand >= (robot.lower + margin)[:, None])
                       & (self.cand <= (robot.upper - margin)[:, None]))
        self.usable = self.in_win & self.in_lim   # (m, 6, K) in the window and the limits
        self.pinned = self.fixed & (np.count_nonzero(self.usable, axis=2) == 1)


def ik_config(robot: RobotModel, base_T_flange: np.ndarray, branch, window_deg=None, *,
              start_deg=None, margin: float = 0.0) -> ConfigIK:
    """Controller joints of Cartesian points in the configuration a program writes.

    Parameters
    ----------
    robot
        Nominal robot: the model the controller computes with.
    base_T_flange
        (n, 4, 4) mm, the controller's flange (faceplate, ``robot.flange`` included) in the
        robot base frame: ``base_T_user @ user_T_tcp @ inv(flange_T_tcp)`` of the program; or a
        function of a slice ``s`` giving those poses (m, 4, 4) of points ``s`` (a long path's
        poses made chunk by chunk, :func:`ofpcomp.compensation.flange_poses`).
    branch
        (n,) int 0..7 (:func:`ofpcomp.model.branch_index`), -1 = keep the point before's.
    window_deg
        (n, 6, 2) float ``[lo, hi)`` controller degrees per axis (module docstring); NaN bound =
        not constrained. None: every axis free. Any object indexed by row slices
        (``window_deg[s]`` -> (m, 6, 2)) of length n does: it is read chunk by chunk.
    start_deg
        (6,) controller joints (deg) the robot stands at before the first point (the reference
        of free axes and the branch of leading -1); None: none.
    margin
        Radians kept from every joint and coupled limit.

    Returns
    -------
    ConfigIK (:func:`ik_config_chunks` gives the same rows chunk by chunk)
    """
    parts = ik_config_chunks(robot, base_T_flange, branch, window_deg, start_deg=start_deg,
                             margin=margin)
    n, b = parts.n, parts.branch
    Jdeg, q, code = np.empty((n, 6)), np.empty((n, 6)), np.empty(n, np.int8)
    for s, part in parts:
        Jdeg[s], q[s], code[s] = part.joints_deg, part.q, part.code
    return ConfigIK(Jdeg, q, b, code)


def ik_config_chunks(robot: RobotModel, base_T_flange, branch, window_deg=None, *,
                     start_deg=None, margin: float = 0.0, most: int | None = None) -> ConfigIKChunks:
    """:func:`ik_config` chunk by chunk (:class:`ConfigIKChunks`), in the chunks of
    :func:`ofpcomp.base.chunks` of at most ``most`` points."""
    return ConfigIKChunks(robot, base_T_flange, branch, window_deg, start_deg=start_deg,
                          margin=margin, most=most)


class ConfigIKChunks:
    """:func:`ik_config` chunk by chunk: iterating gives ``(s, ConfigIK of the points s)`` for
    the slices ``s`` of :func:`ofpcomp.base.chunks` in order (the turns carried from chunk to
    chunk: the rows of the whole-path result, bit for bit), so a caller can use each chunk's
    joints and let them go (the read-back proof of a long program). ``n`` the points,
    ``branch`` (n,) the branches used (ConfigIK.branch). Parameters as :func:`ik_config`;
    ``most`` that of :func:`ofpcomp.base.chunks` (the same rows for any chunk size)."""

    def __init__(self, robot: RobotModel, base_T_flange, branch, window_deg=None, *,
                 start_deg=None, margin: float = 0.0, most: int | None = None):
        if callable(base_T_flange):
            self.pose, n = base_T_flange, len(np.asarray(branch).reshape(-1))
        else:
            T = np.asarray(base_T_flange, float).reshape(-1, 4, 4)
            self.pose, n = T.__getitem__, len(T)
        b_in = np.asarray(branch, int).reshape(-1)
        if b_in.shape != (n,) or np.any((b_in < -1) | (b_in > 7)):
            raise ValueError(f"branch must be ({n},) ints -1..7, got {np.asarray(branch)!r}")
        if window_deg is None or isinstance(window_deg, np.ndarray) or not hasattr(
                window_deg, "__getitem__"):
            window_deg = None if window_deg is None else np.asarray(
                window_deg, float).reshape(n, 6, 2)
        elif len(window_deg) != n:
            raise ValueError(f"window_deg must hold {n} rows, got {len(window_deg)}")
        self.robot, self.n, self.W, self.margin, self.most = robot, n, window_deg, margin, most
        self.start = None if start_deg is None else np.deg2rad(
            np.asarray(start_deg, float).reshape(6))
        b = _resolve_branch(robot, b_in, start_deg)
        self.b = b
        self.branch = np.where(b >= 0, b, -1)

    def __iter__(self):
        robot, n, b, W, margin = self.robot, self.n, self.b, self.W, self.margin
        keys = list(CONFIG_STATUS)
        # the poses one chunk at a time, each point on its own, the turns followed across
        # chunks; the numeric family seeds its branches across the whole batch, so it solves
        # it at once
        numeric = ik_family(robot) == "numeric"
        flange_inv = np.linalg.inv(robot.flange)
        if numeric:
            q_all, found_all = _pick(robot, self.pose(slice(0, n)) @ flange_inv, b)
        turns = _Turns(robot, self.start, margin)
        for s in chunks(n, most=self.most):
            q_sol, found = (q_all[s], found_all[s]) if numeric else _pick(
                robot, self.pose(s) @ flange_inv, b[s])
            c = np.where(b[s] < 0, keys.index("no-config"), 0).astype(np.int8)   # 0: "ok"
            c[(c == 0) & ~found] = keys.index("unreachable")
            sing = np.abs(np.sin(q_sol[:, 4] + robot.dh[0, 4])) < POLICY.wrist_singular_sin
            c[(c == 0) & sing] = keys.index("singular")
            Ws = None if W is None else np.asarray(W[s], float).reshape(-1, 6, 2)
            Jsel, no_win = turns(robot.to_controller(q_sol), found, Ws)
            del q_sol, Ws
            c[(c == 0) & no_win] = keys.index("window")
            qs = robot.from_controller(Jsel)
            c[(c == 0) & ~robot.within_limits(np.nan_to_num(qs), margin)] = keys.index("limits")
            qs[c != 0] = np.nan
            Jd = np.rad2deg(Jsel, out=Jsel)
            Jd[c != 0] = np.nan
            yield s, ConfigIK(Jd, qs, self.branch[s], c)


class _Turns:
    """The turns of the controller joints of chunk after chunk of points, in order (module
    docstring): free axes continue the path from the last solved point (:class:`_Unwrap`, the
    start position before the first), windowed axes take the candidate in their window nearest
    to it, on the turn of the last pinned point - every carry (the unwrap's, the pinned turn
    ``k``, the last solved point's joints) kept from one chunk to the next, so the chunks give
    the bits of one whole-path pass."""

    def __init__(self, robot: RobotModel, start, margin: float):
        self.robot, self.start, self.margin = robot, start, margin
        self.turn = _turnable(robot)
        self.unwrap = _Unwrap()
        self.k = None       # (6,) the pinned turn so far
        self.prev = None    # (1, 6) wrapped joints of the last solved point (row 0 before one)

    def __call__(self, J: np.ndarray, found: np.ndarray, W):
        """(Jsel (m, 6) rad, no_win (m,) bool) for controller joints ``J`` (m, 6) rad of the
        chunk's solutions (``found`` (m,) bool: solved), windows ``W`` (m, 6, 2) deg or None."""
        turn, m = self.turn, len(J)
        Jw = np.where(turn, (J + np.pi) % (2 * np.pi) - np.pi, J)  # wrapped where turns are free
        # reference: the continuous path, on the turn of the last pinned point (the start
        # before); an unsolved point takes the last solved one's (the path's first before one)
        if self.prev is None:
            self.prev = Jw[:1]
        last = np.maximum.accumulate(np.where(found, np.arange(m), -1))
        ref_in = np.where((last >= 0)[:, None], Jw[np.maximum(last, 0)], self.prev)
        self.prev = ref_in[-1:]
        u = self.unwrap(ref_in)
        if self.k is None:
            self.k = (np.zeros(6) if self.start is None
                      else np.round((self.start - u[0]) / (2 * np.pi)))
        c = _Candidates(self.robot, turn, Jw, W, self.margin)
        Jpin = np.take_along_axis(c.cand, np.argmax(c.usable, axis=2)[..., None],
                                  2)[..., 0]
        k_pin = np.where(c.pinned, np.round((Jpin - u) / (2 * np.pi)), np.nan)
        # the turn of the last pinned point, carried from chunk to chunk
        pin = np.maximum.accumulate(np.where(c.pinned, np.arange(m)[:, None], -1), axis=0)
        k = np.where(pin >= 0, np.take_along_axis(np.nan_to_num(k_pin), np.maximum(pin, 0), 0),
                     self.k)
        ref = u + 2 * np.pi * k
        self.k = k[-1]
        # free axes: the continuous value itself (inside the limits or refused); windowed axes:
        # the candidate in the window nearest to it, inside the limits or refused
        cost = np.subtract(c.cand, ref[..., None])   # in place: the values of
        np.abs(cost, out=cost)                        # |cand - ref| + where(in_lim, 0, 1e6)
        cost[~c.in_lim] += 1e6                        # (x + 0.0 is x) and where(in_win,
        cost[~c.in_win] = np.inf                      # cost, inf), fewer temporaries
        best = np.argmin(cost, axis=2)
        Jsel = np.where(turn, np.take_along_axis(c.cand, best[..., None], 2)[..., 0], J)
        return Jsel, (c.fixed & ~c.in_win.any(axis=2)).any(axis=1)

