"""Compensation: CAM path -> target poses -> nominal IK along the path -> joint values that make
the *identified* robot reach the targets (paper Section 3.3, solved exactly).

Data flow (frames named in variables)::

    ToolPath (user frame) --cell--> base_T_tcp (n, 4, 4)
    base_T_tcp --nominal IK, one branch, J4/J6 unwrapped--> q_nominal (n, 6)
    q_nominal --Newton on the identified model--> q_compensated:  FK_identified(q_comp) == base_T_tcp

Every hazard is reported with its point indices (:class:`PathIssue`): unreachable points, joint
limit violations, near-singular points, joint jumps between neighbours (a wrist flip shows as
one), compensation residuals. Callers refuse to write a program while ``blocking`` issues exist
unless the user explicitly allows it.

The hazard rule (one for ``compensate`` and ``check``, :func:`motion_issues`)
-----------------------------------------------------------------------------------------------
Every point is checked, feed or rapid: unreachable, beyond a joint limit (with the cell's margin)
and near-singular (the cell's ``singularity_margins``; blocking unless the cell says
``singular_blocks = false``) block wherever they are. A joint step above the cell's
``max_joint_step_deg`` into point i blocks unless the move into i is a **rapid link in joint
interpolation** (a RAPID point reached by a FANUC ``J`` move, a KRL ``PTP``, a RAPID
``MoveAbsJ``): off the part the arm may swing its joints, but a linear move - or any move to a
feed point, on the surface - may not jump or flip. ofpcomp's writers move to every RAPID point
in joint interpolation (FANUC ``J`` at the joint speed), so a compensated program and the same
program read back by ``check`` are judged alike.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ofpcomp.compensation._cell import Cell
from ofpcomp.base import InputError
from ofpcomp.model import (BRANCH_LABELS, ROT_SCALE_MM, ik_family, refine, singularity_distance,
                           solve_branches)
from ofpcomp.model import Chain
from ofpcomp.model import Geometry
from ofpcomp.model import RobotModel
from ofpcomp.model import JointCompliance, unload
from ofpcomp.paths import RAPID, ToolPath
from ofpcomp.base import DEG, POLICY, chunks, rotation_angle
from ofpcomp.model import pose_error_rows
from ofpcomp.compensation._de import de_offsets
from ofpcomp.compensation._deviation import Deviation, deviation, deviation_rows

#: issue kinds that stop a program from being written unless explicitly allowed
BLOCKING = ("unreachable", "limit", "jump", "residual", "singular", "speed")

#: motion types of a read program that interpolate in joint space (FANUC J, KRL PTP/SPTP, RAPID
#: MoveAbsJ/MoveJ; a CSV program holds joints only and is taken as joint moves, as it is written)
JOINT_MOTIONS = ("J", "PTP", "SPTP", "MoveAbsJ", "MoveJ", "")


@dataclass
class PathIssue:
    """One kind of hazard along a path.

    Attributes
    ----------
    kind
        ``unreachable``, ``limit``, ``singular``, ``jump`` or ``residual``.
    indices
        (k,) int, 0-based point indices concerned.
    message
        What is wrong, for people (names the joints or limits involved).
    """

    kind: str
    indices: np.ndarray
    message: str
    blocks: bool | None = None

    @property
    def blocking(self) -> bool:
        """Stops a program unless allowed: ``blocks`` when set, else the kind is in BLOCKING."""
        return self.kind in BLOCKING if self.blocks is None else bool(self.blocks)

    def describe(self, max_points: int = 8, lines: np.ndarray | None = None) -> str:
        """Message with the first point numbers (1-based, as people count path points) and,
        with ``lines`` ((n,) source lines of the path's points, 0 = unknown), each one's line."""
        def one(i):
            line = 0 if lines is None or i >= len(lines) else int(lines[i])
            return f"{i + 1} (line {line})" if line > 0 else str(i + 1)

        idx = ", ".join(one(int(i)) for i in self.indices[:max_points])
        more = f" and {len(self.indices) - max_points} more" if len(self.indices) > max_points else ""
        return f"{self.kind}: {self.message} at point(s) {idx}{more}"


# ---------------------------------------------------------------------------------------------
def _fibonacci_sphere(n: int = 200) -> np.ndarray:
    i = np.arange(n) + 0.5
    phi = np.arccos(1 - 2 * i / n)
    th = np.pi * (1 + 5**0.5) * i
    return np.column_stack([np.cos(th) * np.sin(phi), np.sin(th) * np.sin(phi), np.cos(phi)])


#: a reference direction closer than this sine to some tool axis is replaced for the whole path
MIN_REFERENCE_SINE = 0.3


def reference_direction(axes: np.ndarray, preferred: np.ndarray) -> np.ndarray:
    """The user-frame direction the TCP x axis follows along a whole path.

    ``preferred`` (the cell's ``x_reference``) when it stays at least asin(0.3) ~ 17 deg away
    from every tool axis; otherwise the direction that stays farthest from all axes, closest to
    ``preferred`` among near-ties. One direction for the whole path keeps the orientation
    continuous (a switch per point would turn the tool by a jump).
    """
    z = np.asarray(axes, float)
    pref = np.asarray(preferred, float) / np.linalg.norm(preferred)
    if z.size == 0:
        return pref
    # |z x c| = sqrt(1 - (z . c)^2) for unit vectors: one matrix product instead of n x k crosses
    if np.sqrt(max(0.0, 1.0 - float(np.abs(z @ pref).max()) ** 2)) >= MIN_REFERENCE_SINE:
        return pref
    cand = _fibonacci_sphere()
    cand = cand[cand @ pref >= 0]
    # the largest |z . c| over the path, chunk by chunk (not an (n, k) matrix); each chunk
    # but the first repeats the point before it, so no product is of a single point
    # (BLAS rounds a matrix-vector product differently) and the maxima are the whole path's
    top = np.zeros(len(cand))
    for sl in chunks(len(z)):
        zc = z[max(sl.start - 1, 0):sl.stop] @ cand.T
        top = np.maximum(top, np.maximum(zc.max(axis=0), -zc.min(axis=0)))  # max |z . c|
    worst = np.sqrt(np.maximum(0.0, 1.0 - top ** 2))
    good = worst >= worst.max() - 0.05
    return cand[good][np.argmax(cand[good] @ pref)]


def make_targets(path: ToolPath, cell: Cell, tool_rotation_deg: float | None = None) -> np.ndarray:
    """Target TCP poses ``base_T_tcp`` (n, 4, 4) of a tool path in a cell.

    TCP position = CL point; TCP z = -(tool axis) (the tool axis points from the tip up the
    tool); TCP x = one reference direction (:func:`reference_direction`) projected onto the
    plane normal to z - the orientation closest to that reference at every point, so it is
    continuous along the path - then turned by ``tool_rotation_deg`` about z.
    """
    rot = cell.tool_rotation_deg if tool_rotation_deg is None else tool_rotation_deg
    z_all = -np.asarray(path.axes, float)
    ref = reference_direction(z_all, cell.x_reference)
    c, s = np.cos(rot * DEG), np.sin(rot * DEG)
    positions = np.asarray(path.positions, float)
    base_T_tcp = np.empty((len(z_all), 4, 4))
    for sl in chunks(len(z_all)):  # per point: a long path's temporaries stay one chunk's
        z = z_all[sl]
        x = ref[None, :] - (z @ ref)[:, None] * z
        x /= np.linalg.norm(x, axis=1, keepdims=True)
        y = np.cross(z, x)
        x, y = c * x + s * y, c * y - s * x
        user_T_tcp = np.zeros((len(z), 4, 4))
        user_T_tcp[:, :3, 0], user_T_tcp[:, :3, 1], user_T_tcp[:, :3, 2] = x, y, z
        user_T_tcp[:, :3, 3] = positions[sl]
        user_T_tcp[:, 3, 3] = 1.0
        base_T_tcp[sl] = cell.base_T_user[None] @ user_T_tcp
    return base_T_tcp


# ---------------------------------------------------------------------------------------------
@dataclass
class PathIK:
    """Nominal IK along a path in one branch.

    Attributes
    ----------
    q
        (n, 6) model joints (rad), continuous along the path (J4/J6 turns unwrapped).
    branch
        Branch index 0..7 and :attr:`label`.
    issues
        Hazards found, each with its point indices.
    limit_margin
        (n,) rad, smallest distance to any joint or coupled limit (negative: violated).
    singularity
        (n, 3) distance from the wrist (rad), elbow (rad) and shoulder (mm) singularities.
    tool_rotation_deg
        The tool rotation used for the targets.
    """

    q: np.ndarray
    branch: int
    issues: list[PathIssue]
    limit_margin: np.ndarray
    singularity: np.ndarray
    tool_rotation_deg: float = 0.0

    @property
    def label(self) -> str:
        return BRANCH_LABELS[self.branch]


def limit_margin(robot: RobotModel, q: np.ndarray) -> np.ndarray:
    """(..., 6 + n_coupled) rad: distance of each controller joint / coupled sum to its nearer
    limit (negative outside), for model joints (..., 6)."""
    J = robot.to_controller(q)
    m = [np.minimum(J - robot.lower, robot.upper - J)]
    for c in robot.coupled:
        s = J @ c.coeffs
        m.append(np.minimum(s - c.lower, c.upper - s)[..., None])
    return np.concatenate(m, axis=-1)


def unwrap_turns(robot: RobotModel, q: np.ndarray) -> np.ndarray:
    """Make a branch's joint path continuous and put every multi-turn joint on the turn that
    keeps the whole path inside its limits with the largest margin.

    ``q`` (..., n, 6) wrapped model joints (the path along axis -2) -> the same shape. Joints are
    unwrapped along the path (``np.unwrap``); a controller joint of one turn has its path's first
    point put inside the range; a joint whose range exceeds 360 deg is shifted by the whole turn
    k * 360 deg (k in -2..2) that maximises its smallest margin over the path (ties: smaller |k|).
    """
    J = robot.to_controller(np.unwrap(q, axis=-2))
    return robot.from_controller(J + _turns(robot, J[..., :1, :], J.min(axis=-2)[..., None, :],
                                             J.max(axis=-2)[..., None, :]))


def _turns(robot: RobotModel, J_first: np.ndarray, Jmin: np.ndarray, Jmax: np.ndarray):
    """(..., 1, 6) rad, the whole turns :func:`unwrap_turns` adds to an unwrapped controller
    joint path, from its first point and its extremes over the path (each (..., 1, 6))."""
    lo, hi = robot.lower, robot.upper
    multi = hi - lo > 2 * np.pi + 1e-9  # 1e-9 rad: float slack of a 360 deg range read in deg
    # one-turn joints: first point into the range
    k1 = np.round((0.5 * (lo + hi) - J_first) / (2 * np.pi))
    ks = np.arange(-2, 3)
    shift = 2 * np.pi * ks[:, None]  # (5, 1)
    # the smallest margin over the path of J + shift: only the path's extremes matter
    mk = np.minimum((Jmin + shift) - lo, hi - (Jmax + shift))  # (..., 5, 6)
    mk = mk - 1e-9 * np.abs(ks)[:, None]  # ties -> the smaller turn
    kbest = ks[np.argmax(mk, axis=-2)][..., None, :]  # (..., 1, 6)
    return 2 * np.pi * np.where(multi, kbest, k1)


def _unwrap_chunk(p: np.ndarray, carry):
    """``np.unwrap(., axis=-2)`` of one chunk of a path, continuing the chunks before it: the
    same bytes as unwrapping the whole path at once (the same operations as numpy's
    ``unwrap`` with period 2 pi; the running sum of corrections is carried into the next
    chunk's cumulative sum, which numpy sums in order).

    ``p`` (..., m, 6) wrapped joints; ``carry`` None for the first chunk, else what the chunk
    before returned. Returns (unwrapped (..., m, 6), carry).
    """
    period = 2 * np.pi
    ext = p if carry is None else np.concatenate([carry[0], p], axis=-2)
    dd = np.diff(ext, axis=-2)
    low, high = -period / 2, period / 2
    ddmod = np.mod(dd - low, period) + low
    np.copyto(ddmod, high, where=(ddmod == low) & (dd > 0))
    ph = ddmod - dd
    np.copyto(ph, 0, where=abs(dd) < period / 2)
    up = np.array(p, dtype=float)
    start = 0 if carry is None else 1  # the first point of the path is never corrected
    if carry is not None and carry[1] is not None:
        cum = np.cumsum(np.concatenate([carry[1], ph], axis=-2), axis=-2)[..., 1:, :]
    else:
        cum = np.cumsum(ph, axis=-2)
    up[..., 1 - start:, :] = p[..., 1 - start:, :] + cum
    last = cum[..., -1:, :] if cum.shape[-2] else (None if carry is None else carry[1])
    return up, (p[..., -1:, :], last)


def _margins(cell: Cell, robot: RobotModel):
    lim = np.full(6 + len(robot.coupled), cell.limit_margin_deg * DEG)
    sing = np.array([cell.singularity_margins[0] * DEG, cell.singularity_margins[1] * DEG,
                     cell.singularity_margins[2]])
    return lim, sing


@dataclass
class _Evaluation:
    """Per-point hazard flags of candidate joint paths, leading dims (...) over candidates."""

    margin: np.ndarray  # (..., n, 6 + nc) limit margins, rad
    limit_bad: np.ndarray  # (..., n, 6 + nc)
    sing: np.ndarray  # (..., n, 3) singularity distances
    sing_bad: np.ndarray  # (..., n, 3)
    step: np.ndarray  # (..., n - 1) largest controller-joint step, rad
    jump: np.ndarray  # (..., n - 1)
    unreachable: np.ndarray  # (..., n)

    singular_blocks: bool = True

    def score(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(blocking points, near-singular points, -closeness); smaller is better."""
        return self.score_of(self.parts(), self.singular_blocks)

    def parts(self) -> tuple:
        """What the score sums and minimises over the points, per candidate: counts of
        unreachable, limit, jump and near-singular points, the smallest limit margin and the
        smallest wrist distance (a path's parts are its chunks' combined by :meth:`add_parts`)."""
        return (self.unreachable.sum(-1), self.limit_bad.any(-1).sum(-1), self.jump.sum(-1),
                self.sing_bad.any(-1).sum(-1), self.margin.min(axis=(-1, -2)),
                self.sing[..., 0].min(-1))

    @staticmethod
    def add_parts(a: tuple, b: tuple) -> tuple:
        """The :meth:`parts` of two pieces of a path together."""
        return (*(x + y for x, y in zip(a[:4], b[:4])), *(np.minimum(x, y) for x, y in zip(a[4:], b[4:])))

    @staticmethod
    def score_of(parts: tuple, singular_blocks: bool) -> tuple:
        """:meth:`score` from :meth:`parts`."""
        unreachable, limit, jump, singular, margin, wrist = parts
        blocking = unreachable + limit + jump + (singular if singular_blocks else 0)
        return blocking, singular, -np.minimum(margin, 0.2 * wrist)

    def drop_first(self) -> "_Evaluation":
        """This evaluation without its first point (a point of the chunk before, evaluated
        only for the step into the chunk); the steps all stay."""
        cut = {f: getattr(self, f)[..., 1:, :] for f in ("margin", "limit_bad", "sing", "sing_bad")}
        return replace(self, **cut, unreachable=self.unreachable[..., 1:])


def _evaluate(robot, q, reachable, wrist_centre, cell: Cell, link=None) -> _Evaluation:
    """Hazard flags of the module's rule. ``link`` (n,) bool: the move into point i is a rapid
    link in joint interpolation; only such a move may step a joint by more than the cell's
    ``max_joint_step_deg`` (None: no point is)."""
    lim, sm = _margins(cell, robot)
    margin = limit_margin(robot, q)
    sing = singularity_distance(robot, q, wrist_centre)
    step = np.abs(np.diff(robot.to_controller(q), axis=-2)).max(axis=-1)
    # "not <=": a NaN joint (or step) is a jump, never a pass
    jump = ~(step <= cell.max_joint_step_deg * DEG)
    if link is not None:
        jump &= ~np.asarray(link, bool)[1:]
    return _Evaluation(margin, ~(margin >= lim), sing, ~(sing >= sm), step, jump, ~reachable,
                       cell.singular_blocks)


def _issues(robot, q, ev: _Evaluation, cell: Cell) -> list[PathIssue]:
    """Issues of one candidate path (no leading dims)."""
    issues: list[PathIssue] = []
    if ev.unreachable.any():
        issues.append(PathIssue("unreachable", np.flatnonzero(ev.unreachable),
                                "the wrist centre is out of the arm's reach"))
    names = robot.limit_names()
    for k in np.flatnonzero(ev.limit_bad.any(axis=0)):
        idx = np.flatnonzero(ev.limit_bad[:, k])
        J = np.rad2deg(robot.to_controller(q[idx[0]]))
        issues.append(PathIssue("limit", idx,
                                f"{names[k]} beyond its limit (with {cell.limit_margin_deg:g} deg margin)"
                                + (f", J{k + 1} = {J[k]:.2f} deg" if k < 6 else "")))
    for k, name in enumerate(("wrist (J5 near 0)", "elbow (arm stretched)",
                              "shoulder (wrist centre near the J1 axis)")):
        if ev.sing_bad[:, k].any():
            issues.append(PathIssue("singular", np.flatnonzero(ev.sing_bad[:, k]),
                                    f"near the {name} singularity (cell singularity_margins "
                                    f"{', '.join(f'{m:g}' for m in cell.singularity_margins)})",
                                    blocks=cell.singular_blocks))
    if ev.jump.any():
        idx = np.flatnonzero(ev.jump)
        issues.append(PathIssue("jump", idx + 1,
                                f"a joint moves more than {cell.max_joint_step_deg:g} deg between "
                                f"neighbours on a feed or linear move (largest "
                                f"{np.rad2deg(np.nanmax(ev.step[idx])):.1f} deg; a wrist "
                                "flip or a turn through a singularity)"))
    return issues


def motion_issues(robot: RobotModel, q: np.ndarray, cell: Cell,
                  link: np.ndarray | None = None) -> list[PathIssue]:
    """The hazards of a joint path by the module's one rule (limits, near-singular points and
    jumps; see the module docstring), for any program, ours or read from a file.

    Parameters
    ----------
    q
        (n, 6) model joints (rad).
    link
        (n,) bool, the move into point i is a rapid link in joint interpolation (None: none).
    """
    q = np.asarray(q, float)
    return _issues(robot, q, _evaluate_chunked(robot, q, cell, link), cell)


def _evaluate_chunked(robot: RobotModel, q: np.ndarray, cell: Cell, link=None) -> _Evaluation:
    """:func:`_evaluate` of one (n, 6) joint path chunk by chunk (the forward kinematics of
    the singularity check and the margins of one chunk at a time): the per-point flags and steps
    :func:`_issues` reads, the same values as the whole-path evaluation; ``margin`` and ``sing``
    (only scored, never read by :func:`_issues`) are kept for the last chunk alone."""
    n = len(q)
    if n <= 1 or len(chunks(n)) == 1:
        return _evaluate(robot, q, np.ones(n, bool), None, cell, link)
    nl = 6 + len(robot.coupled)
    limit_bad, sing_bad = np.empty((n, nl), bool), np.empty((n, 3), bool)
    step, jump = np.empty(n - 1), np.empty(n - 1, bool)
    lk = None if link is None else np.asarray(link, bool)
    ev = None
    for sl in chunks(n):
        # the chunk with the point before it: the step into its first point is judged here
        a = max(sl.start - 1, 0)
        ev = _evaluate(robot, q[a:sl.stop], np.ones(sl.stop - a, bool), None, cell,
                       None if lk is None else lk[a:sl.stop])
        k = sl.start - a  # 1 where the point before was added
        limit_bad[sl], sing_bad[sl] = ev.limit_bad[k:], ev.sing_bad[k:]
        step[a:sl.stop - 1], jump[a:sl.stop - 1] = ev.step, ev.jump
    return replace(ev, limit_bad=limit_bad, sing_bad=sing_bad, step=step, jump=jump,
                   unreachable=np.zeros(n, bool))


def _best(ev: _Evaluation) -> int:
    """Index (into the flattened leading dims) of the best candidate."""
    return _best_of(*ev.score())


#: closeness (rad) within which two candidates tie; the first of them (the lower index) wins.
#: The two wrist twins (J4 +- 180 deg, J5 negated, J6 +- 180 deg) have the same limit margin
#: under symmetric limits, computed from joints that differ in the last bits only: without a
#: tolerance the choice between them follows rounding (a solver's last digit, a CAM file's
#: sixth decimal) instead of the path.
TIE_RAD = 1e-9


def _best_of(blocking, singular, neg_close) -> int:
    """Index (into the flattened leading dims) of the best of candidates' :meth:`_Evaluation.score`:
    fewest blocking points, then fewest near-singular points, then the largest closeness up to
    :data:`TIE_RAD`, then the lowest index."""
    blocking, singular, neg_close = (np.ravel(x) for x in (blocking, singular, neg_close))
    first = np.lexsort((singular, blocking))[0]
    tied = (blocking == blocking[first]) & (singular == singular[first])
    valid = tied & ~np.isnan(neg_close)  # a NaN closeness never wins nor ties
    if not valid.any():  # every tied closeness NaN: the order of the counts alone
        return int(first)
    close = valid & (neg_close <= neg_close[valid].min() + TIE_RAD)
    return int(np.flatnonzero(close)[0])


def _candidates(cell: Cell, branch) -> list[int]:
    choice = cell.branch if branch is None else branch
    if choice == "auto":
        return list(range(8))
    return [BRANCH_LABELS.index(choice) if isinstance(choice, str) else int(choice)]


def path_ik(robot: RobotModel, base_T_tcp: np.ndarray, cell: Cell, tool: np.ndarray | None = None,
            branch: int | str | None = None, cutting: np.ndarray | None = None) -> PathIK:
    """Nominal IK along a path, one branch for the whole path.

    Parameters
    ----------
    base_T_tcp
        (n, 4, 4) targets.
    cell
        Limits margin, singularity margins and jump threshold; the branch when ``branch`` is None.
    tool
        (6,) ``flange_T_tcp`` (mm, rad); default the cell's utool.
    branch
        Index, label or ``"auto"``: the branch with the fewest blocking points, then the fewest
        near-singular points, then the largest limit / wrist margin.
    cutting
        (n,) bool, the feed points (default all); a RAPID point is moved to in joint
        interpolation, so the step into it may exceed the jump threshold (module docstring).

    A closed-form arm is solved in chunks of :data:`ofpcomp.base.CHUNK_POINTS` points
    (:class:`_ChunkedIK`): the branches are scored chunk by chunk (the score is sums and minima
    over the points; the turns need only each branch's first point and extremes), then only the
    chosen branch is solved for the whole path - the same joints as solving everything at once.
    The numeric IK follows its solutions along the whole batch and is solved in one piece.
    """
    g = Geometry(tool=cell.utool_geometry_rad if tool is None else tool)
    cand = _candidates(cell, branch)
    link = None if cutting is None else ~np.asarray(cutting, bool)
    if ik_family(robot) == "numeric" or len(base_T_tcp) == 0:
        return _path_ik_whole(robot, base_T_tcp, cell, g, cand, link)
    ik = _ChunkedIK(robot, base_T_tcp, g, cell, link)
    b = cand[ik.best(cand)] if len(cand) > 1 else cand[0]
    q, reach, W = ik.path(b)
    one = ik.evaluate(q, reach, W)
    return PathIK(q, b, _issues(robot, q, one, cell), one.margin.min(axis=1), one.sing)


def _path_ik_whole(robot, base_T_tcp, cell, g, cand, link) -> PathIK:
    """:func:`path_ik` with every candidate branch solved for the whole path at once."""
    br = solve_branches(robot, base_T_tcp, g, branches=cand)
    q = unwrap_turns(robot, np.moveaxis(br.q[:, cand], 1, 0))  # (c, n, 6)
    W = None if br.wrist_centre is None else br.wrist_centre[None]  # None: numeric IK
    ev = _evaluate(robot, q, br.reachable[:, cand].T, W, cell, link)
    i = _best(ev)
    one = _Evaluation(*(getattr(ev, f)[i] for f in _PER_POINT), ev.singular_blocks)
    return PathIK(q[i], cand[i], _issues(robot, q[i], one, cell), one.margin.min(axis=1), one.sing)


#: the per-point fields of :class:`_Evaluation`, in order
_PER_POINT = ("margin", "limit_bad", "sing", "sing_bad", "step", "jump", "unreachable")


class _ChunkedIK:
    """The closed-form IK of a path chunk by chunk (:func:`path_ik`).

    Each chunk's branches are solved, unwrapped continuing the chunk before
    (:func:`_unwrap_chunk`) and judged together with the last point of the chunk before (for
    the step into the chunk's first point). One pass gives every candidate's first point and
    extremes (its whole turns, :func:`_turns`), a second its score; each pass solves the chunks
    again (a path of one chunk is solved once).
    """

    def __init__(self, robot, base_T_tcp, g, cell, link):
        self.robot, self.T, self.g, self.cell, self.link = robot, base_T_tcp, g, cell, link
        self.slices = chunks(len(base_T_tcp))
        self._kept = None  # the one chunk of a short path, solved once

    def _solve(self, sl, cand):
        """(q (c, m, 6) wrapped, reachable (c, m), wrist centre (m, 3)) of chunk ``sl``."""
        if self._kept is not None and set(cand) <= set(self._kept[0]):
            br = self._kept[1]
        else:
            br = solve_branches(self.robot, self.T[sl], self.g, branches=cand)
            if len(self.slices) == 1:
                self._kept = (list(cand), br)
        return np.moveaxis(br.q[:, cand], 1, 0), br.reachable[:, cand].T, br.wrist_centre

    def _controller(self, cand):
        """Per chunk: (slice, unwrapped controller joints (c, m, 6), reachable, wrist centre)."""
        carry = None
        for sl in self.slices:
            qw, reach, W = self._solve(sl, cand)
            up, carry = _unwrap_chunk(qw, carry)
            yield sl, self.robot.to_controller(up), reach, W

    def _turns(self, cand):
        """(c, 1, 6) whole turns of each candidate (:func:`unwrap_turns`)."""
        first = lo = hi = None
        for _, J, _, _ in self._controller(cand):
            jmin, jmax = J.min(axis=-2)[..., None, :], J.max(axis=-2)[..., None, :]
            if first is None:
                first, lo, hi = J[..., :1, :], jmin, jmax
            else:
                lo, hi = np.minimum(lo, jmin), np.maximum(hi, jmax)
        return _turns(self.robot, first, lo, hi)

    def _judged(self, cand, turns):
        """Per chunk: (slice, joints (c, m, 6), the :class:`_Evaluation` of its points and of
        the steps into them)."""
        prev = None
        for sl, J, reach, W in self._controller(cand):
            q = self.robot.from_controller(J + turns)
            if prev is None:
                ev = _evaluate(self.robot, q, reach, W[None], self.cell,
                               None if self.link is None else self.link[sl])
            else:  # with the chunk before's last point: the step into this chunk's first
                qe = np.concatenate([prev[0], q], axis=-2)
                link = None if self.link is None else self.link[sl.start - 1:sl.stop]
                ev = _evaluate(self.robot, qe, np.concatenate([prev[1], reach], axis=-1),
                               np.concatenate([prev[2], W])[None], self.cell, link).drop_first()
            prev = (q[..., -1:, :], reach[..., -1:], W[-1:])
            yield sl, q, ev

    def best(self, cand) -> int:
        """Index into ``cand`` of the best branch (:func:`_best`), scored chunk by chunk."""
        total = None
        for _, _, ev in self._judged(cand, self._turns(cand)):
            part = ev.parts()
            total = part if total is None else _Evaluation.add_parts(total, part)
        return _best_of(*_Evaluation.score_of(total, self.cell.singular_blocks))

    def path(self, b):
        """(q (n, 6), reachable (n,), wrist centre (n, 3)) of branch ``b``, turns chosen."""
        n = len(self.T)
        J, reach, W = np.empty((n, 6)), np.empty(n, bool), np.empty((n, 3))
        for sl, Jc, rc, Wc in self._controller([b]):
            J[sl], reach[sl], W[sl] = Jc[0], rc[0], Wc
        turns = _turns(self.robot, J[:1], J.min(axis=0)[None], J.max(axis=0)[None])
        return self.robot.from_controller(J + turns), reach, W

    def evaluate(self, q, reach, W) -> _Evaluation:
        """The :class:`_Evaluation` of one branch's whole path (n, 6), judged in chunks."""
        n, nl = len(q), 6 + len(self.robot.coupled)
        out = _Evaluation(np.empty((n, nl)), np.empty((n, nl), bool), np.empty((n, 3)),
                          np.empty((n, 3), bool), np.empty(max(n - 1, 0)),
                          np.empty(max(n - 1, 0), bool), np.empty(n, bool),
                          self.cell.singular_blocks)
        for sl in self.slices:
            a = max(sl.start - 1, 0)  # with the point before: the step into the chunk
            ev = _evaluate(self.robot, q[a:sl.stop], reach[a:sl.stop], W[a:sl.stop], self.cell,
                           None if self.link is None else self.link[a:sl.stop])
            k = sl.start - a
            for f in ("margin", "limit_bad", "sing", "sing_bad", "unreachable"):
                getattr(out, f)[sl] = getattr(ev, f)[k:]
            out.step[a:sl.stop - 1], out.jump[a:sl.stop - 1] = ev.step, ev.jump
        return out


#: whole-path solutions the rotation search tries, best sampled candidate first, before it
#: settles for the one with the fewest blocking points
ROTATION_TRIES = 4
#: cells per unit of the rotation search's feature space (positions over the path's size, unit
#: axes) in which each first point stands for the others: the pool it samples from
SAMPLE_GRID = 128
#: largest pool the farthest-point sampling runs over (a coarser grid beyond)
SAMPLE_POOL = 20000


def search_rotation(robot, path: ToolPath, cell: Cell, step_deg: float = 20.0,
                    max_points: int = 100):
    """Tool rotation about the tool axis (and branch) with the best margins.

    The rotations -180..180 deg in ``step_deg`` steps times the candidate branches are scored
    together in one batch on at most ``max_points`` points spread over the path's geometry
    (:func:`rotation_samples`) and the point after each (blocking points first, then
    near-singular points, then the smallest limit / wrist margin; a joint step is judged only
    between a sample and the point after it, a real step of the path). The best is solved on
    the whole path; if it blocks there, the next ones (:data:`ROTATION_TRIES` in all) are
    tried, and the first that does not block - else the one with the fewest blocking points -
    is taken.

    Returns
    -------
    (PathIK, base_T_tcp (n, 4, 4))
    """
    sub = _with_successors(rotation_samples(path.positions, path.axes, max_points), len(path))
    sub_path = ToolPath(path.positions[sub], path.axes[sub])
    # the reference direction belongs to the whole path, not to the sample
    ref_cell = replace(cell, x_reference=reference_direction(-path.axes, cell.x_reference))
    rots = np.arange(-180.0, 180.0, step_deg)
    T = np.concatenate([make_targets(sub_path, ref_cell, r) for r in rots])
    cand = _candidates(cell, None)
    br = solve_branches(robot, T, Geometry(tool=cell.utool_geometry_rad), branches=cand)
    m = len(sub)
    qb = br.q[:, cand].reshape(len(rots), m, len(cand), 6).transpose(0, 2, 1, 3)  # (R, c, m, 6)
    q = unwrap_turns(robot, qb)
    reach = br.reachable[:, cand].reshape(len(rots), m, len(cand)).transpose(0, 2, 1)
    W = None if br.wrist_centre is None else br.wrist_centre.reshape(len(rots), 1, m, 3)
    ev = _evaluate(robot, q, reach, W, ref_cell, _link_sample(path, sub))
    best = None
    for k, i in enumerate(_ranked(ev.score(), ROTATION_TRIES)):
        rot, b = float(rots[i // len(cand)]), cand[i % len(cand)]
        T = make_targets(path, ref_cell, rot)
        pik = path_ik(robot, T, ref_cell, branch=b, cutting=_cutting(path))
        pik.tool_rotation_deg = rot
        blocking = len(np.unique(np.concatenate(
            [np.asarray(x.indices, int) for x in pik.issues if x.blocking] + [np.empty(0, int)])))
        if best is None or blocking < best[0]:
            best = (blocking, pik, T)
        if not blocking:
            break
    return best[1], best[2]


def rotation_samples(positions: np.ndarray, axes: np.ndarray, max_points: int = 100) -> np.ndarray:
    """(k,) ascending indices of at most ``max_points`` points spread over a path's geometry:
    where the rotation search scores its candidates.

    Each point is a feature ``[position / size, axis]`` (size: the diagonal of the positions'
    box, at least 1 mm); of the points in one cell of a :data:`SAMPLE_GRID` grid of that space
    the first stands for all (a path that passes a place many times - back-and-forth sweeps, a
    CAM path of many passes - counts it once; the grid is coarsened while the pool exceeds
    :data:`SAMPLE_POOL`). The samples are the path's first and last points and the extremes of
    every feature (the reach, the tilts), then farthest-point sampling over the pool (the next
    sample is the one farthest from all chosen; ties to the lower index). Index-even samples of
    a many-pass path alias to a few places; these do not depend on how often a place is passed.
    """
    n = len(positions)
    if n <= max_points:
        return np.arange(n)
    cols = [positions[:, d] for d in range(3)] + [axes[:, d] for d in range(3)]
    lo = np.array([c.min() for c in cols[:3]])
    size = max(float(np.linalg.norm([c.max() for c in cols[:3]] - lo)), 1.0)

    def features(idx):
        return np.concatenate([(positions[idx] - lo) / size, axes[idx]], axis=1)

    grid = SAMPLE_GRID
    while True:
        # each point's cell as one number (exact in float64: below (2 grid + 1)^6 < 2^53)
        key = np.zeros(n)
        for d, c in enumerate(cols):
            key *= 2 * grid + 1
            key += np.floor((c - lo[d]) * (grid / size)) if d < 3 else np.floor((c + 1.0) * grid)
        pool = np.sort(np.unique(key, return_index=True)[1])
        if len(pool) <= SAMPLE_POOL or grid <= 1:
            break
        grid //= 2
    seeds = np.r_[0, n - 1, [c.argmin() for c in cols], [c.argmax() for c in cols]]
    seeds = seeds[np.sort(np.unique(seeds, return_index=True)[1])][:max_points]
    F = features(pool)
    chosen = list(seeds)
    dist = np.full(len(pool), np.inf)
    for i in seeds:
        dist = np.minimum(dist, np.linalg.norm(F - features([i])[0], axis=1))
    while len(chosen) < max_points:
        j = int(np.argmax(dist))
        if not dist[j] > 0.0:  # every place of the pool is sampled
            break
        chosen.append(int(pool[j]))
        dist = np.minimum(dist, np.linalg.norm(F - F[j], axis=1))
    return np.unique(np.asarray(chosen, int))


def _with_successors(sub: np.ndarray, n: int) -> np.ndarray:
    """(k,) ascending: the samples ``sub`` and the point after each (a real step of the path)."""
    return np.unique(np.r_[sub, sub[sub + 1 < n] + 1])


def _ranked(score: tuple, k: int) -> list[int]:
    """The indices (into the flattened leading dims) of the ``k`` best candidates of a
    :meth:`_Evaluation.score`, best first (each the :func:`_best_of` of those not yet taken)."""
    blocking, singular, neg_close = (np.ravel(x).astype(float) for x in score)
    order: list[int] = []
    for _ in range(min(k, len(blocking))):
        i = _best_of(blocking, singular, neg_close)
        order.append(i)
        blocking = blocking.copy()
        blocking[i] = np.inf  # taken: behind every other candidate
    return order


def nominal_path(robot: RobotModel, path: ToolPath, cell: Cell) -> tuple[PathIK, np.ndarray]:
    """Targets and nominal IK of a path in a cell: the tool rotation searched when the cell
    asks for it, else the cell's fixed rotation.

    Returns
    -------
    (PathIK, base_T_tcp (n, 4, 4))
    """
    if cell.rotation_search:
        return search_rotation(robot, path, cell)
    T = make_targets(path, cell)
    pik = path_ik(robot, T, cell, cutting=_cutting(path))
    pik.tool_rotation_deg = cell.tool_rotation_deg
    return pik, T


def _link_sample(path: ToolPath, sub: np.ndarray) -> np.ndarray:
    """(m,) bool link flags of sampled points ``sub`` (ascending) for the rotation search: the
    step into a sample is judged for jumps only from the point just before it on the path, and
    not into a RAPID point (a rapid link may swing, as on the whole path). The search only ranks
    candidates; the chosen one is judged move by move on the whole path."""
    sub = np.asarray(sub, int)
    rapid = ~_cutting(path)[sub]
    return np.r_[True, (np.diff(sub) != 1) | rapid[1:]]


def _cutting(path: ToolPath) -> np.ndarray:
    """(n,) bool: feed (cutting) points of a path."""
    if path.kind is None:
        return np.ones(len(path.positions), bool)
    return np.asarray(path.kind) != RAPID


# ---------------------------------------------------------------------------------------------
@dataclass
class Compensation:
    """Joint-space compensation of a path.

    Attributes
    ----------
    q
        (n, 6) compensated model joints (rad).
    position_residual
        (n,) mm, |target - FK_identified(q)|.
    rotation_residual
        (n,) rad.
    solver
        ``newton`` or ``de``.
    iterations
        (n,) solver iterations / generations per point.
    issues
        Residuals above tolerance, joints moved off the nominal branch.
    """

    q: np.ndarray
    position_residual: np.ndarray
    rotation_residual: np.ndarray
    solver: str
    iterations: np.ndarray
    issues: list[PathIssue] = field(default_factory=list)
    #: (seed, solution) :class:`~ofpcomp.compensation._deviation.Deviation` from the targets
    #: through the identified chain, when asked for (``compensate_joints(axes=...)``, the
    #: newton solver: from its own forward kinematics); None otherwise
    deviations: tuple | None = None


#: residual a solver's joints may leave (mm, deg), by solver (``POLICY.residual_newton`` /
#: ``residual_de``: why those values)
RESIDUAL_TOLERANCE = {"newton": POLICY.residual_newton, "de": POLICY.residual_de}


def _chord_newton(robot, base_T_tcp, q0, identified, tol_mm=POLICY.compensate_tol_mm,
                  tol_rad=POLICY.compensate_tol_deg * DEG,
                  max_chord=6, axes=None):
    """Newton with the Jacobian frozen at the nominal joints (the chord method), then full
    Newton/LM (:func:`ofpcomp.model._ik.refine`) for any point the chord steps did not converge.

    The identified robot differs from the nominal one by about a millimetre, so the solution is
    ~1e-3 rad from the seed and one Jacobian (inverted once) contracts the error by about 1e-3
    per step: four cheap forward-kinematics steps reach 1e-12 mm where full Newton would rebuild
    and solve the Jacobian at every step.

    Every point is solved on its own, so the path is solved in chunks of
    :data:`ofpcomp.base.CHUNK_POINTS` (bounded temporaries: the Jacobians and their inverses of
    one chunk, not of the whole path).

    With ``axes`` (n, 3) (the tool axes, :func:`~ofpcomp.compensation._deviation.deviation`)
    the deviations of the seed and of the solution from the targets come too, from the poses
    the steps computed anyway (the same bytes as ``fk_deviation`` of those joints through the
    identified chain, without its two forward-kinematics passes).

    Returns (q (n, 6), position residual (n,) mm, rotation residual (n,) rad, iterations (n,),
    (seed, solution) :class:`Deviation` with ``axes``, else None).
    """
    chain = Chain(robot, identified)
    n = len(q0)
    q, pe, re, it = np.empty((n, 6)), np.empty(n), np.empty(n), np.empty(n, int)
    seen = None if axes is None else (Deviation.empty(n), Deviation.empty(n))
    for sl in chunks(n):
        q[sl], pe[sl], re[sl], it[sl], rows = _chord_newton_chunk(
            chain, robot, base_T_tcp[sl], q0[sl], identified, tol_mm, tol_rad, max_chord)
        if seen is not None:
            target = rows[0]
            for out, E in zip(seen, rows[1:]):
                out.put(sl, deviation_rows(target, E, axes[sl]))
    return q, pe, re, it, seen


def _chord_newton_chunk(chain, robot, base_T_tcp, q0, identified, tol_mm, tol_rad, max_chord):
    """:func:`_chord_newton` of one chunk of points (the same arguments, ``chain`` built); also
    returns the rows (3, 4, m) of the targets and of the poses at the seed and at the solution.

    The targets, poses and errors are held component-major (rows ``[R | p]`` (3, 4, m), errors
    (6, m), :func:`ofpcomp.model.pose_error_rows`): every step is whole-array operations over
    the points, with the same bytes as the per-pose (m, 4, 4) layout (tests/test_compensate.py).
    While every point is still stepping (the usual case: all take the same steps) no array is
    gathered by index."""
    target = np.ascontiguousarray(base_T_tcp[:, :3].transpose(1, 2, 0))  # (3, 4, m) rows
    E, J = chain.joint_jacobian(q0, component_major=True)
    E_seed, E_last = E, E.copy()          # the poses at the seed; at each point's latest joints
    try:
        Jinv = np.linalg.inv(J)
    except np.linalg.LinAlgError:  # a singular point: leave it all to the damped solver
        Jinv = None
    q = np.array(q0, float)
    n = len(q)
    it = np.zeros(n, int)
    pe, re = np.full(n, np.inf), np.full(n, np.inf)
    active = np.arange(n)
    at = slice(None)  # the points still stepping: all of them (views, no gathers) or ``active``
    cost = np.full(n, np.inf)
    steps = max_chord if Jinv is not None else 0
    for k in range(steps + 1):
        if k:
            E = chain.fk(q[at], component_major=True)
            E_last[..., at] = E
        e = pose_error_rows(target[..., at], E)  # (6, a)
        p_err = np.sqrt((e[0] * e[0] + e[1] * e[1]) + e[2] * e[2])
        r_err = np.sqrt((e[3] * e[3] + e[4] * e[4]) + e[5] * e[5])
        pe[at], re[at] = p_err, r_err
        c = p_err + ROT_SCALE_MM * r_err
        # a chord step that did not shrink the error (far from the solution, unreachable):
        # back to the seed, full Newton/LM takes over
        worse = ~(c < 0.5 * cost[at])
        if k and worse.any():
            q[active[worse]] = q0[active[worse]]
            E_last[..., active[worse]] = E_seed[..., active[worse]]
        cost[at] = c
        settled = (p_err <= tol_mm) & (r_err <= tol_rad)
        go_on = ~settled & ~(worse & (k > 0))
        if k == steps or not go_on.any():
            break
        if not go_on.all():
            active, e = active[go_on], e[:, go_on]
            at = active
        # (a, 6) C-ordered errors and inverses: the einsum of the per-pose layout, same bytes
        q[at] += np.einsum("nij,nj->ni", Jinv[at], np.ascontiguousarray(e.T))
        it[at] += 1
    todo = np.flatnonzero(~((pe <= tol_mm) & (re <= tol_rad)))
    if len(todo):  # what the chord steps did not settle: full Newton / LM from there
        res = refine(robot, base_T_tcp[todo], q[todo], identified, tol_mm=tol_mm, tol_rad=tol_rad)
        q[todo], pe[todo], re[todo] = res.q, res.position_error, res.rotation_error
        it[todo] += res.iterations
        E_last[..., todo] = chain.fk(q[todo], component_major=True)
    return q, pe, re, it, (target, E_seed, E_last)


def compensate_joints(robot: RobotModel, base_T_tcp: np.ndarray, q_nominal: np.ndarray,
                      identified: Geometry, *, solver: str = "newton", tol_mm: float | None = None,
                      tol_deg: float | None = None, seed: int = 0, progress=None,
                      axes: np.ndarray | None = None) -> Compensation:
    """Joints that make the identified robot reach the targets.

    Parameters
    ----------
    base_T_tcp
        (n, 4, 4) targets.
    q_nominal
        (n, 6) nominal IK solution (the seed; the branch to stay in).
    identified
        Identified geometry with the cell's TCP as tool and the robot base as base.
    solver
        ``newton``: batched Newton/LM to 1e-9 mm; ``de``: the paper's DE-solved joint offsets
        (Eq. 23-26), see :mod:`ofpcomp.compensation._de`.
    axes
        Optional (n, 3) tool axes: the ``newton`` solver then also gives the deviations of the
        seed and of the solution from the targets (``Compensation.deviations``).
    """
    seen = None
    if solver == "newton":
        q, pe, re, it, seen = _chord_newton(robot, base_T_tcp, q_nominal, identified, axes=axes)
    elif solver == "de":
        q, it = de_offsets(robot, base_T_tcp, q_nominal, identified, seed=seed, progress=progress)
        T = Chain(robot, identified).fk(q)
        pe = np.linalg.norm(T[:, :3, 3] - base_T_tcp[:, :3, 3], axis=1)
        re = rotation_angle(T[:, :3, :3], base_T_tcp[:, :3, :3])
    else:
        raise InputError(f"unknown solver {solver!r}; expected 'newton' or 'de'")
    tol_mm = RESIDUAL_TOLERANCE[solver][0] if tol_mm is None else tol_mm
    tol_deg = RESIDUAL_TOLERANCE[solver][1] if tol_deg is None else tol_deg
    issues = []
    bad = (pe > tol_mm) | (re > tol_deg * DEG) | ~np.isfinite(pe)
    if bad.any():
        issues.append(PathIssue("residual", np.flatnonzero(bad),
                                f"compensation residual above {tol_mm:g} mm / {tol_deg:g} deg "
                                f"(largest {np.nanmax(pe):.3g} mm)"))
    far = np.abs(q - q_nominal).max(axis=1) > POLICY.max_compensation_deg * DEG
    if far.any():
        issues.append(PathIssue("jump", np.flatnonzero(far),
                                "compensated joints left the nominal configuration by more than "
                                f"{POLICY.max_compensation_deg:g} deg"))
    return Compensation(q, pe, re, solver, it, issues, seen)


def compensate_compliant(robot: RobotModel, base_T_tcp: np.ndarray, q_nominal: np.ndarray,
                         identified, compliance: JointCompliance, *,
                         axes: np.ndarray | None = None, **kwargs) -> Compensation:
    """Joints that make the identified *compliant* robot reach the targets.

    :func:`compensate_joints` on the geometric model gives the loaded joints ``q_l``
    (``FK(q_l) = target``); :func:`ofpcomp.model.unload` turns them into the commands ``q`` with
    ``q + dq(q) = q_l``; the residuals are re-measured through ``FK(q + dq(q))`` (the loaded
    joints of the fixed point's verifying pass: no torque pass of its own).

    Parameters
    ----------
    base_T_tcp : (n, 4, 4) targets
    q_nominal : (n, 6) nominal IK (seed and branch)
    identified : Geometry (deviations + the cell's TCP)
    compliance : the identified compliance
    axes : optional (n, 3) tool axes: ``Compensation.deviations`` is then ``(None, after)``, the
        solution's deviation from the targets through the compliant model, from the poses the
        re-measuring computes anyway (the same bytes as ``fk_deviation`` of the commanded joints
        through that model, without its second compliant forward-kinematics pass)
    kwargs : passed to ``compensate_joints`` (``solver``, ``seed``, ``progress``, tolerances)

    Returns
    -------
    :class:`Compensation` of the commanded joints
    """
    comp = compensate_joints(robot, base_T_tcp, q_nominal, identified, **kwargs)
    # the commands and the joints they load to, from the fixed point's verifying pass
    q, it, loaded = unload(robot, compliance, comp.q, loaded=True)
    chain = Chain(robot, identified)  # FK(loaded): the bytes of compliant_fk of q
    return remeasured(replace(comp, q=q, iterations=comp.iterations + it), base_T_tcp,
                      lambda sl: chain.fk(loaded[sl]), "the compliant model", kwargs,
                      axes=axes)


def remeasured(comp: Compensation, base_T_tcp: np.ndarray, T, model: str,
               kwargs: dict, axes: np.ndarray | None = None) -> Compensation:
    """``comp`` with its residuals re-measured: ``T`` (n, 4, 4) the poses its joints reach through
    ``model`` (words for the issue) - or ``T(sl)`` giving them for the slice ``sl`` of its
    joints (no whole-path poses) - against the targets; tolerances ``tol_mm``/``tol_deg`` of ``kwargs`` or
    the solver's. With ``axes`` (n, 3) the deviation of those poses from the targets
    (:func:`~ofpcomp.compensation._deviation.deviation`) becomes ``deviations = (None, it)``;
    otherwise ``deviations`` is None."""
    n = len(comp.q)
    pe, re = np.empty(n), np.empty(n)
    after = None if axes is None else Deviation.empty(n)
    for sl in chunks(n):  # each point as in one whole-path pass
        Tc = T(sl) if callable(T) else T[sl]
        re[sl] = rotation_angle(Tc[:, :3, :3], base_T_tcp[sl, :3, :3])
        if after is None:
            pe[sl] = np.linalg.norm(Tc[:, :3, 3] - base_T_tcp[sl, :3, 3], axis=1)
        else:  # its distance and angle are the residuals' (the same bytes, computed once)
            dev = deviation(base_T_tcp[sl], Tc, axes[sl], angle=re[sl])
            after.put(sl, dev)
            pe[sl] = dev.norm
    tol_mm = kwargs.get("tol_mm") or RESIDUAL_TOLERANCE[comp.solver][0]
    tol_deg = kwargs.get("tol_deg") or RESIDUAL_TOLERANCE[comp.solver][1]
    issues = [i for i in comp.issues if i.kind != "residual"]
    bad = (pe > tol_mm) | (re > np.deg2rad(tol_deg)) | ~np.isfinite(pe)
    if bad.any():
        issues.insert(0, PathIssue("residual", np.flatnonzero(bad),
                                   f"compensation residual above {tol_mm:g} mm / {tol_deg:g} deg "
                                   f"through {model} (largest {np.nanmax(pe):.3g} mm)"))
    return replace(comp, position_residual=pe, rotation_residual=re, issues=issues,
                   deviations=None if after is None else (None, after))
