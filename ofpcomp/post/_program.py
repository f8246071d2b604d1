"""What every post-processor takes and gives: :class:`ProgramSpec` (the settings of a program),
:class:`WrittenProgram` (what a writer produced), :class:`ReadProgram` (what a reader found) and
the :class:`PointRecorder` readers collect points with. The registry that picks a post-processor
by format key or suffix is :mod:`ofpcomp.post._registry`; the post-processors:

========== ============================== ============ ===============================
key        module                          suffixes     program
========== ============================== ============ ===============================
fanuc-ls   :mod:`ofpcomp.post._fanuc_ls`   .LS          TP ASCII, joint or Cartesian P[]
kuka-krl   :mod:`ofpcomp.post._kuka_krl`   .src + .dat  DEF/END, E6AXIS points, PTP C_PTP
abb-rapid  :mod:`ofpcomp.post._abb_rapid`  .mod         MODULE, jointtarget, MoveAbsJ
csv        :mod:`ofpcomp.post._csv`        .csv         ``j1..j6[,x,y,z,w,p,r]``
========== ============================== ============ ===============================

The post-processors know nothing about kinematics. They take **controller joints in degrees** --
what the pendant shows and the program stores; the caller has already mapped model joints to
controller joints (FANUC J2/J3 coupling, KUKA axis signs ...) -- and write text. Every writer
returns the joint values exactly as written (parsed back from the text) so the caller can measure
the rounding error through the identified model; every reader returns the controller joints the
program holds.

Cartesian programs (``ProgramSpec.positions == "cartesian"``, issue 14): the caller also gives
the pose of the TCP in the user frame of every point (``user_T_tcp``, what the controller's
NOMINAL model gives for the compensated joints) and its geometric branch (``branch``,
``ofpcomp.model.branch_index``: ``4*back + 2*down + flip``); each writer maps the branch to its
configuration and takes the turn part from the controller joints. Readers do no IK: a Cartesian
point has a NaN joint row and a pose in ``ReadProgram.user_T_tcp``, with the branch and the
joint windows (:data:`ReadProgram.joint_window_deg`) its configuration allows.

Usage::

    from ofpcomp.post import ProgramSpec, write_program, read_program
    out = write_program("fanuc-ls", joints_deg, ProgramSpec(name="blade 7", speed_mm_s=40),
                        "out/")
    back = read_program(out.paths[0])
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path

import numpy as np

from ofpcomp.base import InputError, chunks

#: CREATE/MODIFIED date written when none is given (programs are deterministic: no clock)
DEFAULT_DATE = datetime(2000, 1, 1, 0, 0, 0)


@dataclass
class ProgramSpec:
    """Everything a program needs besides the joint values.

    Attributes
    ----------
    name
        Raw program name (file stem, PARTNO ...); sanitised per controller. Empty: the stem of
        the output path.
    comment
        Raw CAM text for the program comment; sanitised (FANUC COMMENT keeps 16 characters, the
        full text goes in remark lines).
    uframe, utool
        Frame numbers. FANUC ``UFRAME_NUM``/``UTOOL_NUM`` and the UF/UT of every P[] (UFRAME
        0..10, UTOOL 1..10); KRL ``$BASE = BASE_DATA[uframe]``, ``$TOOL = TOOL_DATA[utool]``
        (0 = ``$NULLFRAME``). RAPID uses ``tool_name`` / ``wobj_name`` instead.
    speed_mm_s
        TCP speed in mm/s, a number or (n,) per point; ``speed_mm_s[i]`` applies to the move that
        ends at point i. FANUC L moves (whole mm/sec) and RAPID ``\\V:=``. The FANUC/KRL
        approach move to point 0 uses ``approach_speed_pct`` instead; RAPID approaches at
        ``speed_mm_s[0]``. KRL axis moves cannot carry a TCP speed (see ``joint_speed_pct``).
    cnt
        Blending: FANUC ``CNT<cnt>`` and KRL ``C_PTP`` with ``$APO.CPTP = cnt`` (0..100); RAPID
        zone ``z<zone_mm>``. ``None`` = exact stop everywhere (FANUC ``FINE``, RAPID ``fine``).
        The first (approach) and the last point are always exact stops.
    motion
        FANUC only: ``"linear"`` (L moves with joint-representation positions; the controller
        moves the TCP on straight lines) or ``"joint"`` (J moves at ``joint_speed_pct``). KRL
        (PTP) and RAPID (MoveAbsJ) always interpolate in joint space.
    approach_speed_pct
        Speed in % of the first move (FANUC J, KRL PTP), 1..100.
    joint_speed_pct
        Axis speed in % for FANUC ``motion="joint"`` and for the KRL path PTP moves, 1..100.
    zone_mm
        RAPID predefined zone radius when ``cnt`` is not None (0, 1, 5, 10, 15, 20, 30, 40, 50,
        60, 80, 100, 150, 200).
    decimals
        Joint decimals; ``None`` = the format default (5; CSV 6, see :mod:`ofpcomp.post._common`).
    max_lines
        Split limit (lines per program / module); ``None`` = format default (FANUC 9999, KRL
        1400, RAPID 5000; the RoboDK figures in docs/formats.md). Longer paths are split into
        sub-programs ``NAME_001`` ... called in order by a main program ``NAME``.
    date
        FANUC CREATE / MODIFIED stamp; default :data:`DEFAULT_DATE`.
    tool_name, wobj_name
        RAPID tooldata / wobjdata names; default ``tool0`` / ``wobj0``.
    targets_xyzwpr
        Optional (n, 6) float, target x,y,z (mm), w,p,r (deg) per point; written by the CSV post.
    pass_starts
        Optional (k,) int, the points a rapid (non-cutting) link moves to: a pass starts there.
        A program longer than ``max_lines`` is split at the last pass start that fits, so no
        sub-program begins in the middle of a pass where there is a rapid link to split at
        (:func:`ofpcomp.post._common.chunk_bounds`).
    rapid
        Optional (n,) bool, the points reached by a rapid link (off the part). They are moved to
        in joint interpolation: FANUC ``J`` at ``joint_speed_pct`` even with ``motion="linear"``
        (a rapid link may swing the joints, a linear move may not flip); KRL PTP and RAPID
        MoveAbsJ are joint moves anyway.
    positions
        ``"joint"`` (joint-representation targets; the programs of before issue 14, byte for
        byte) or ``"cartesian"`` (Cartesian targets with their configuration; needs
        ``user_T_tcp`` and ``branch``).
    user_T_tcp
        (n, 4, 4) float, mm: the pose of the TCP in the program's user frame (FANUC UF, KRL
        BASE, RAPID wobj) that the controller's NOMINAL model gives for ``joints_deg``; required
        for Cartesian programs (rigid: orthonormal rotation within 1e-6, last row 0 0 0 1).
    branch
        (n,) int 0..7, the geometric branch of every point (``ofpcomp.model.branch_index`` =
        ``4*back + 2*down + flip``; back: J1 faces away from the wrist centre, down: elbow down,
        flip: controller J5 < 0); required for Cartesian programs. Each writer maps it to its
        configuration (FANUC F/N U/D T/B, KUKA S, ABB cfx) and takes the turn part (FANUC turn
        numbers, KUKA T, ABB cf1/cf4/cf6) from ``joints_deg``.
    base_T_user, flange_T_tcp
        Optional (4, 4) float, mm: the cell's user frame in the robot base and the tool in the
        flange. KRL writes them as ``$BASE``/``$TOOL``, RAPID as ``wobjdata``/``tooldata``;
        FANUC writes only the UF/UT numbers and a remark with the values (the controller's
        UFRAME[n]/UTOOL[n] must hold them).
    tool_mass_kg
        Mass of the tool for RAPID's ``loaddata`` (> 0), kg.
    """

    name: str = ""
    comment: str = ""
    uframe: int = 1
    utool: int = 1
    speed_mm_s: float | np.ndarray = 50.0
    cnt: int | None = 100
    motion: str = "linear"
    approach_speed_pct: int = 10
    joint_speed_pct: int = 20
    zone_mm: float = 1.0
    decimals: int | None = None
    max_lines: int | None = None
    date: datetime | None = None
    tool_name: str = ""
    wobj_name: str = ""
    targets_xyzwpr: np.ndarray | None = None
    pass_starts: np.ndarray | None = None
    rapid: np.ndarray | None = None
    positions: str = "joint"
    user_T_tcp: np.ndarray | None = None
    branch: np.ndarray | None = None
    base_T_user: np.ndarray | None = None
    flange_T_tcp: np.ndarray | None = None
    tool_mass_kg: float = 5.0

    @property
    def cartesian(self) -> bool:
        """The program is written with Cartesian targets."""
        return self.positions == "cartesian"

    def validated(self, n: int) -> "ProgramSpec":
        """Check the settings that do not depend on the format; raises InputError."""
        if self.cnt is not None and not (0 <= int(self.cnt) <= 100):
            raise InputError(f"cnt must be 0..100 or None (exact stop), got {self.cnt}")
        if self.motion not in ("linear", "joint"):
            raise InputError(f"motion must be 'linear' or 'joint', got {self.motion!r}")
        for what in ("approach_speed_pct", "joint_speed_pct"):
            v = getattr(self, what)
            if not (1 <= v <= 100) or int(v) != v:
                raise InputError(f"{what} must be a whole number 1..100, got {v}")
        if self.pass_starts is not None:
            ps = np.asarray(self.pass_starts)
            if (ps.ndim != 1 or not np.issubdtype(ps.dtype, np.integer)
                    or (len(ps) and (ps.min() < 0 or ps.max() >= n))):
                raise InputError(f"pass_starts must be point indices 0..{n - 1}")
        if self.targets_xyzwpr is not None:
            t = np.asarray(self.targets_xyzwpr, dtype=float)
            if t.shape != (n, 6) or not np.isfinite(t).all():
                raise InputError(f"targets_xyzwpr must be a finite ({n}, 6) array, got {t.shape}")
        if self.rapid is not None and np.shape(self.rapid) != (n,):
            raise InputError(f"rapid must be an ({n},) bool array, got shape {np.shape(self.rapid)}")
        if self.positions not in ("joint", "cartesian"):
            raise InputError(f"positions must be 'joint' or 'cartesian', got {self.positions!r}")
        for what in ("base_T_user", "flange_T_tcp"):
            if getattr(self, what) is not None:
                check_rigid(getattr(self, what), what, single=True)
        m = self.tool_mass_kg
        if isinstance(m, bool) or not isinstance(m, (int, float, np.number)) or not (
                np.isfinite(m) and 0 < m <= 10000):
            raise InputError(f"tool_mass_kg must be a number > 0 and <= 10000 kg, got {m!r}")
        if self.cartesian:
            if self.user_T_tcp is None or self.branch is None:
                raise InputError("a Cartesian program needs user_T_tcp (the TCP pose of every "
                                 "point) and branch (its configuration)")
            check_rigid(self.user_T_tcp, "user_T_tcp", n=n)
            b = np.asarray(self.branch)
            if (b.shape != (n,) or not np.issubdtype(b.dtype, np.integer)
                    or (n and (b.min() < 0 or b.max() > 7))):
                raise InputError(f"branch must be an ({n},) int array of 0..7, got shape "
                                 f"{b.shape} dtype {b.dtype}")
        return self


#: largest deviation from an orthonormal rotation a pose may have (|R^T R - I|, |det R - 1|)
RIGID_TOL = 1e-6


def check_rigid(T, what: str, *, n: int | None = None, single: bool = False) -> np.ndarray:
    """A finite rigid transform (4, 4) (``single``) or batch (n, 4, 4); InputError otherwise.

    Rigid: rotation orthonormal within :data:`RIGID_TOL` with determinant +1, last row
    ``0 0 0 1``. Returns the float64 array.
    """
    a = np.asarray(T, dtype=np.float64)
    shape = (4, 4) if single else (n, 4, 4)
    if a.shape != shape or not np.isfinite(a).all():
        raise InputError(f"{what} must be a finite {shape} array of poses, got shape {a.shape}"
                         + ("" if a.shape != shape else " with non-finite values"))
    b = a.reshape(-1, 4, 4)
    bad = np.empty(len(b), bool)
    for s in chunks(len(b)):   # a long path's (m, 3, 3) temporaries one chunk's
        R = b[s, :3, :3]
        off = np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max(axis=(1, 2))
        bad[s] = (off > RIGID_TOL) | (np.abs(np.linalg.det(R) - 1.0) > RIGID_TOL) | (
            np.abs(b[s, 3] - [0.0, 0.0, 0.0, 1.0]).max(axis=1) > 0)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InputError(f"{what}{'' if single else f' point {i + 1}'} is not a rigid transform "
                         f"(rotation orthonormal with det +1 within {RIGID_TOL:g}, last row "
                         "0 0 0 1)")
    return a


class RowArray:
    """An (n, ...) float64 array kept as compact per-row data and made row by row when asked
    for: a long Cartesian program's poses (n, 4, 4) from the (n, 6) or (n, 7) numbers of its
    targets, its joint windows (n, 6, 2) from the turn bits or quadrants (a few bytes a point).

    ``make(*parts_of_rows)`` -> (m, ...) float64 must compute each row from that row's parts
    alone (elementwise), so rows made in any grouping are bit for bit the rows of the whole.

    ``a[rows]`` (an int, slice, int or bool array; a tuple indexes the rows made) gives what the
    whole array would give; ``numpy.asarray(a)`` makes the whole array (chunk by chunk);
    ``len``, ``shape``, ``ndim``, ``dtype``; ``nbytes`` is what is held. Assigning to it
    (``a[i] = ...``) makes and keeps the whole array first.

    Parameters
    ----------
    make
        ``make(*parts)`` -> (m, *tail) float64 of the parts' rows (m, ...).
    parts
        Arrays of n rows each.
    tail
        The shape of one row made, e.g. ``(4, 4)``.
    """

    dtype = np.dtype(np.float64)

    def __init__(self, make, parts, tail: tuple[int, ...]):
        self.make = make
        self.parts = tuple(parts)
        self.shape = (len(self.parts[0]),) + tuple(tail)
        self._full: np.ndarray | None = None

    @property
    def ndim(self) -> int:
        return len(self.shape)

    @property
    def nbytes(self) -> int:
        return self._full.nbytes if self._full is not None else sum(p.nbytes for p in self.parts)

    def __len__(self) -> int:
        return self.shape[0]

    def rows(self, index) -> np.ndarray:
        """(m, *tail) float64 of the rows ``index`` (a slice, int or bool array)."""
        if self._full is not None:
            return self._full[index]
        out = self.make(*(p[index] for p in self.parts))
        return np.asarray(out, dtype=np.float64).reshape((-1,) + self.shape[1:])

    def __getitem__(self, key):
        rest: tuple = ()
        if isinstance(key, tuple):
            key, rest = (key[0] if key else slice(None)), key[1:]
        if self._full is not None or key is Ellipsis or key is None:
            return np.asarray(self)[(key,) + rest]
        if isinstance(key, (int, np.integer)):
            out = self.rows(np.array([key]))[0]
            return out[rest] if rest else out
        out = self.rows(key)
        return out[(slice(None),) + rest] if rest else out

    def __setitem__(self, key, value) -> None:
        if self._full is None:
            self._full = np.asarray(self)
        self._full[key] = value

    def __array__(self, dtype=None, copy=None) -> np.ndarray:
        if self._full is not None:
            out = self._full
        else:
            out = np.empty(self.shape)
            for s in chunks(len(self)):
                out[s] = self.rows(s)
        return out if dtype is None else out.astype(dtype, copy=False)

    def __iter__(self):
        for s in chunks(len(self)):
            yield from self.rows(s)

    def __repr__(self) -> str:
        return f"RowArray(shape={self.shape}, made by {getattr(self.make, '__name__', self.make)})"

    def joined(self, others: list["RowArray"]) -> "RowArray | None":
        """One RowArray of this and ``others`` in order (the same ``make``), else None."""
        if not others:
            return self
        if any(o.make is not self.make or o._full is not None for o in others) or \
                self._full is not None:
            return None
        parts = [np.concatenate([p] + [o.parts[j] for o in others])
                 for j, p in enumerate(self.parts)]
        return RowArray(self.make, parts, self.shape[1:])



@dataclass
class WrittenProgram:
    """What a writer produced.

    Attributes
    ----------
    fmt
        Format key.
    name
        Program name as written (sanitised).
    paths
        Every file written; the main program first (FANUC main + sub-programs, KRL .src/.dat
        pairs, RAPID modules).
    programs
        Program / module names in ``paths`` order of the programs (one per program, not per file).
    joints_deg
        (n, 6) float, the joint values exactly as written, parsed back from the text.
    joints_float32_deg
        (n, 6) float, the same values as a controller that stores 32-bit floats holds them (a
        Cartesian program: a :class:`RowArray`, made when asked for; its read-back does not use
        them).
    line_counts
        Lines of every file in ``paths``.
    points_per_program
        Points in each motion program (one entry if the program was not split).
    decimals
        Joint decimals used.
    warnings
        Anything the caller should know (rounded speeds, renamed files, split programs ...).
    user_T_tcp
        Cartesian programs: (n, 4, 4) float, the poses exactly as written (built from the
        values parsed back from the text); None for joint programs. ``joints_deg`` is then the
        controller joints the writer was given. KRL and RAPID give a :class:`RowArray` (the
        written numbers, the poses made by rows), as for ``joint_window_deg``.
    branch
        Cartesian programs: (n,) int 0..7 as written (the configuration read back).
    joint_window_deg
        Cartesian programs: (n, 6, 2) float ``[lo, hi)`` controller degrees that the written turn
        part allows per axis, NaN = not constrained (see :class:`ReadProgram`).
    """

    fmt: str
    name: str
    paths: list[Path]
    programs: list[str]
    joints_deg: np.ndarray
    joints_float32_deg: np.ndarray
    line_counts: list[int]
    points_per_program: list[int]
    decimals: int
    warnings: list[str] = field(default_factory=list)
    user_T_tcp: np.ndarray | None = None
    branch: np.ndarray | None = None
    joint_window_deg: np.ndarray | None = None


@dataclass
class ReadProgram:
    """A program read back: the joint path it holds and its settings.

    Attributes
    ----------
    fmt
        Format key.
    name
        Program name (FANUC /PROG, KRL DEF, RAPID MODULE; CSV file stem).
    comment
        Program comment, if the format has one.
    joints_deg
        (n, 6) float, controller joints in degrees, in execution order (sub-programs that the
        main program calls and that sit beside it are followed); NaN rows where the point is
        a Cartesian target (readers do no IK); when every point is Cartesian, a read-only NaN
        broadcast (no (n, 6) array held).
    speed
        (n,) float, programmed speed of the move to each point (NaN if none / a register).
    speed_unit
        (n,) str, unit of ``speed`` (``mm/sec``, ``%``, ``mm/s`` ...).
    fine
        (n,) bool, exact stop at the point.
    motion
        (n,) str, motion type (``J``, ``L``, ``PTP``, ``MoveAbsJ`` ...).
    uframe, utool
        Frame numbers of the first point (FANUC UF/UT, KRL BASE/TOOL number); None if unknown.
    tool_name, wobj_name
        RAPID tool and work object of the first move ("" otherwise).
    targets_xyzwpr
        (n, 6) float targets if the file has them (CSV), else None.
    files
        Every file read, the given one first.
    source_file
        (n,) int, index into ``files`` of the file each point came from.
    source_line
        (n,) int, 1-based line of the motion instruction (CSV: the row).
    warnings
        What the reader skipped or found odd (each names file and line).
    cartesian
        (n,) bool, the point is a Cartesian target (all False for a joint program).
    user_T_tcp
        (n, 4, 4) float, mm: the TCP pose of every Cartesian target in the program's user frame,
        NaN on joint targets; None if the program has no Cartesian target. A KRL or RAPID
        program in its writer's layout whose every point is Cartesian gives a :class:`RowArray`
        (the numbers read, 48-56 bytes a point; ``[rows]`` and ``numpy.asarray`` give the
        float64 poses, bit for bit those of a whole array), as for ``joint_window_deg`` (the
        T bits / quadrants read).
    branch
        (n,) int: 0..7 (``4*back + 2*down + flip``) from the configuration written, -1 where
        the program gives none (joint targets; KRL LIN without S: the controller keeps the
        current configuration); None if the program has no Cartesian target.
    joint_window_deg
        (n, 6, 2) float, ``[lo, hi)`` controller degrees that the turn part of the
        configuration allows for each axis (FANUC turn t of an axis: ``[-180 + 360 t, 180 +
        360 t)``; KUKA T bit k: ``[-inf, 0)`` if set else ``[0, inf)``; ABB cf of axes 1/4/6:
        ``[90 cf, 90 cf + 90)``), NaN = not constrained; None if the program has no Cartesian
        target.
    base_T_user, flange_T_tcp
        (4, 4) float, mm: the user frame and tool the program itself defines (KRL ``$BASE`` /
        ``$TOOL`` / ``BASE_DATA`` / ``TOOL_DATA``, RAPID wobjdata ``uframe * oframe`` and
        tooldata ``tframe``), else None. FANUC: None (UF/UT numbers only, in ``uframe`` /
        ``utool``).
    """

    fmt: str
    name: str
    joints_deg: np.ndarray
    speed: np.ndarray
    speed_unit: np.ndarray
    fine: np.ndarray
    motion: np.ndarray
    source_file: np.ndarray
    source_line: np.ndarray
    files: list[Path]
    comment: str = ""
    uframe: int | None = None
    utool: int | None = None
    tool_name: str = ""
    wobj_name: str = ""
    targets_xyzwpr: np.ndarray | None = None
    warnings: list[str] = field(default_factory=list)
    cartesian: np.ndarray | None = None
    user_T_tcp: np.ndarray | None = None
    branch: np.ndarray | None = None
    joint_window_deg: np.ndarray | None = None
    base_T_user: np.ndarray | None = None
    flange_T_tcp: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.cartesian is None:
            self.cartesian = np.zeros(len(self.joints_deg), dtype=bool)


class PointRecorder:
    """Collects points while a reader walks a program (one call per motion line, or one call
    per run of motion lines), then builds the arrays of a :class:`ReadProgram`.

    A Cartesian point is recorded with its pose (``pose=`` / ``poses=``): its joint row is NaN
    (the reader does no IK), and its branch (-1 if the configuration gives none) and joint
    windows (NaN = not constrained) go with it. Joint points cost nothing extra.
    """

    def __init__(self) -> None:
        self.joints: list[tuple[float, ...]] = []
        self.speed: list[float] = []
        self.unit: list[str] = []
        self.fine: list[bool] = []
        self.motion: list[str] = []
        self.file: list[int] = []
        self.line: list[int] = []
        self.files: list[Path] = []
        self.warnings: list[str] = []
        #: reader-specific state (frames of the first point, flags for warnings given once ...)
        self.meta: dict = {}
        #: Cartesian points among the lists above: (position in the lists, pose, branch, window)
        self._cart: list[tuple[int, np.ndarray, int, np.ndarray | None]] = []
        #: finished runs of points as arrays, in order (the lists above hold the newest points);
        #: each the 7 columns and None (joint points only) or (cartesian, poses, branch, window)
        self._blocks: list[tuple] = []

    def file_index(self, path: Path) -> int:
        """Index of ``path`` in :attr:`files`, adding it if new."""
        if path not in self.files:
            self.files.append(path)
        return self.files.index(path)

    def add(self, joints: tuple[float, ...] | None, speed: float, unit: str, fine: bool,
            motion: str, file_idx: int, line: int, *, pose: np.ndarray | None = None,
            branch: int = -1, window: np.ndarray | None = None) -> None:
        """Record one point: a joint target (``joints``, 6 degrees) or a Cartesian one
        (``pose`` (4, 4) mm in the user frame, ``joints`` ignored; ``branch`` 0..7 or -1,
        ``window`` (6, 2) degrees or None)."""
        if pose is not None:
            self._cart.append((len(self.joints), np.asarray(pose, dtype=np.float64), int(branch),
                               None if window is None else np.asarray(window, np.float64)))
            joints = _NAN6
        self.joints.append(tuple(joints))
        self.speed.append(speed)
        self.unit.append(unit)
        self.fine.append(fine)
        self.motion.append(motion)
        self.file.append(file_idx)
        self.line.append(line)

    def add_many(self, joints: np.ndarray | None, speed: np.ndarray, unit: np.ndarray,
                 fine: np.ndarray, motion: np.ndarray, file_idx: int, line: np.ndarray, *,
                 poses=None, cartesian: np.ndarray | None = None,
                 branch: np.ndarray | None = None, window=None) -> None:
        """Record k points at once, after those recorded so far.

        Parameters
        ----------
        joints
            (k, 6) float (ignored on Cartesian rows); None: every row is Cartesian.
        speed
            (k,) float.
        unit, motion
            (k,) str.
        fine
            (k,) bool.
        file_idx
            Index into :attr:`files` of all k points.
        line
            (k,) int, 1-based lines.
        poses
            Optional (k, 4, 4) float, the poses of Cartesian points (an array or a
            :class:`RowArray`, kept as it is).
        cartesian
            Optional (k,) bool, which rows are Cartesian (default: all, when ``poses`` is given).
        branch
            Optional (k,) int 0..7 or -1 (default -1).
        window
            Optional (k, 6, 2) float joint windows (default NaN; an array or a
            :class:`RowArray`).
        """
        self._flush()
        k = len(speed)
        extra = None
        if joints is None and poses is None:
            raise ValueError("joints None needs poses (every row Cartesian)")
        if poses is not None:
            cart = (np.ones(k, bool) if cartesian is None
                    else np.asarray(cartesian, dtype=bool).reshape(k))
            extra = (cart, _rows_or_array(poses, (k, 4, 4)),
                     np.full(k, -1, np.int64) if branch is None
                     else np.asarray(branch, dtype=np.int64).reshape(k),
                     np.full((k, 6, 2), np.nan) if window is None
                     else _rows_or_array(window, (k, 6, 2)))
        self._blocks.append((
            None if joints is None else np.asarray(joints, dtype=np.float64).reshape(k, 6),
            np.asarray(speed, dtype=np.float64), np.asarray(unit, dtype=str),
            np.asarray(fine, dtype=bool), np.asarray(motion, dtype=str),
            np.full(k, file_idx, dtype=np.int64), np.asarray(line, dtype=np.int64), extra))

    def _flush(self) -> None:
        if self.joints:
            k = len(self.joints)
            extra = None
            if self._cart:
                at = [c[0] for c in self._cart]
                cart = np.zeros(k, bool)
                cart[at] = True
                poses = np.full((k, 4, 4), np.nan)
                poses[at] = [c[1] for c in self._cart]
                branch = np.full(k, -1, np.int64)
                branch[at] = [c[2] for c in self._cart]
                window = np.full((k, 6, 2), np.nan)
                for c in self._cart:
                    if c[3] is not None:
                        window[c[0]] = c[3]
                extra = (cart, poses, branch, window)
                self._cart.clear()
            self._blocks.append((
                np.array(self.joints, dtype=np.float64).reshape(-1, 6),
                np.array(self.speed, dtype=np.float64), np.array(self.unit, dtype=str),
                np.array(self.fine, dtype=bool), np.array(self.motion, dtype=str),
                np.array(self.file, dtype=np.int64), np.array(self.line, dtype=np.int64), extra))
            for lst in (self.joints, self.speed, self.unit, self.fine, self.motion, self.file,
                        self.line):
                lst.clear()

    def __len__(self) -> int:
        return len(self.joints) + sum(len(b[1]) for b in self._blocks)

    def build(self, fmt: str, name: str, main: Path, **kw) -> ReadProgram:
        """The :class:`ReadProgram`; raises InputError if the program holds no point or a value
        read is not finite (a joint of a joint target, a pose entry of a Cartesian one)."""
        self._flush()
        blocks = [b for b in self._blocks if len(b[1])]
        if not blocks:
            raise InputError("the program holds no positions to read (no joint positions and "
                             "no Cartesian positions)", file=main)
        # column by column, each block's piece let go once joined: a long program's blocks and
        # its whole columns are never all held at once
        self._blocks = []
        cols = [list(c) for c in zip(*(b[:7] for b in blocks))]
        extra = [(len(b[1]), b[7]) for b in blocks] if any(b[7] is not None for b in blocks) \
            else None
        sizes = [len(b[1]) for b in blocks]
        del blocks
        joints = _joined_joints(cols[0], sizes)
        cols[0] = None
        speed, unit, fine, motion, file, line = (_joined(cols, k) for k in range(1, 7))
        extras = _cartesian_columns(extra) if extra is not None else None
        cart = np.zeros(len(joints), bool) if extras is None else extras[0]

        def where(i: int) -> dict:
            return {"file": self.files[int(file[i])] if self.files else main,
                    "line": int(line[i]) or None}

        bad = ~np.isfinite(joints).all(axis=1) & ~cart  # 1e400 parses as inf: not a joint value
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise InputError(f"point {i + 1}: joint values must be finite numbers of degrees, "
                             f"got {', '.join(f'{v:g}' for v in joints[i])}", **where(i))
        if extras is not None:
            _, poses, branch, window = extras
            joints = _nan_where(cart, joints)
            bad = cart & ~_finite_rows(poses)
            if bad.any():
                i = int(np.flatnonzero(bad)[0])
                raise InputError(f"point {i + 1}: Cartesian position values must be finite "
                                 "numbers (mm, degrees)", **where(i))
            bad = (branch < -1) | (branch > 7) | (~cart & (branch != -1))
            if bad.any():
                i = int(np.flatnonzero(bad)[0])
                raise InputError(f"point {i + 1}: configuration branch {branch[i]} is not "
                                 "0..7", **where(i))
            bad = _bad_windows(window)
            if bad.any():
                i = int(np.flatnonzero(bad)[0])
                raise InputError(f"point {i + 1}: joint window must be [lo, hi) with lo < hi",
                                 **where(i))
            kw.update(user_T_tcp=poses, branch=branch, joint_window_deg=window)
        speed = np.where(np.isfinite(speed), speed, np.nan)  # an unreadable speed is unknown
        return ReadProgram(
            fmt=fmt, name=name, joints_deg=joints, speed=speed, speed_unit=unit, fine=fine,
            motion=motion, source_file=file, source_line=line, files=list(self.files),
            warnings=list(self.warnings), cartesian=cart, **kw)


_NAN6 = (np.nan,) * 6


def _joined(cols: list, k: int) -> np.ndarray:
    """Column ``k`` of the blocks' pieces ``cols[k]`` joined; the pieces are let go."""
    pieces, cols[k] = cols[k], None
    return pieces[0] if len(pieces) == 1 else np.concatenate(pieces)


def _joined_joints(pieces: list, sizes: list[int]):
    """The joints column of the blocks: (n, 6) float, the blocks without joints (None: every
    row Cartesian) NaN; a read-only NaN broadcast (no memory) when no block has joints."""
    n = sum(sizes)
    if all(p is None for p in pieces):
        return np.broadcast_to(np.float64(np.nan), (n, 6))
    if len(pieces) == 1:
        return pieces[0]
    out = np.empty((n, 6))
    at = 0
    for i, (p, k) in enumerate(zip(pieces, sizes)):
        out[at:at + k] = np.nan if p is None else p
        pieces[i] = None
        at += k
    return out


def _nan_where(cart: np.ndarray, joints: np.ndarray) -> np.ndarray:
    """``joints`` NaN on the Cartesian rows ``cart`` (a broadcast NaN stays as it is)."""
    if not joints.flags.writeable and np.isnan(joints[:1]).all() and joints.strides == (0, 0):
        return joints
    return np.where(cart[:, None], np.nan, joints)


def _finite_rows(a) -> np.ndarray:
    """(n,) bool: every entry of a row of ``a`` (n, ...) finite (by chunks: a RowArray is made
    a chunk at a time)."""
    out = np.empty(len(a), bool)
    for s in chunks(len(a)):
        r = a[s]
        out[s] = np.isfinite(r.reshape(len(r), -1)).all(axis=1)
    return out


def _bad_windows(window) -> np.ndarray:
    """(n,) bool: a row of ``window`` (n, 6, 2) with an axis not ``[lo, hi)``, lo < hi, or
    NaN in one end only (by chunks)."""
    out = np.empty(len(window), bool)
    for s in chunks(len(window)):
        w = window[s]
        lo, hi = w[..., 0], w[..., 1]
        out[s] = ((np.isnan(lo) != np.isnan(hi)) | (lo >= hi)).any(axis=1)
    return out


def _rows_or_array(a, shape: tuple[int, ...]):
    """``a`` as it is if a :class:`RowArray` of ``shape``, else a float64 array of it."""
    if isinstance(a, RowArray):
        if a.shape != shape:
            raise ValueError(f"RowArray of shape {a.shape}, expected {shape}")
        return a
    return np.asarray(a, dtype=np.float64).reshape(shape)


def _cartesian_columns(blocks: list[tuple]) -> tuple:
    """(cartesian (n,), poses (n, 4, 4), branch (n,), window (n, 6, 2)) of blocks ``(k,
    extra)``; joint blocks (extra None) filled with False / NaN / -1 / NaN, and the poses of
    rows that are not Cartesian NaN. A program whose every row is Cartesian, with poses and
    windows given as :class:`RowArray` of one kind each, keeps them so (joined)."""
    lazy = _joined_rows(blocks)
    if lazy is not None:
        return lazy
    n = sum(k for k, _ in blocks)
    out = [np.zeros(n, bool), np.full((n, 4, 4), np.nan), np.full(n, -1, np.int64),
           np.full((n, 6, 2), np.nan)]
    at = 0
    for i, (k, extra) in enumerate(blocks):
        if extra is not None:
            for o, v in zip(out, extra):
                o[at:at + k] = np.asarray(v)
            blocks[i] = (k, None)
        at += k
    cart, poses, branch, window = out
    poses[~cart] = np.nan
    return cart, poses, branch, window


def _joined_rows(blocks: list[tuple]) -> tuple | None:
    """:func:`_cartesian_columns` of blocks that are all Cartesian with :class:`RowArray`
    poses and windows (the same ``make`` each), else None."""
    extras = [e for _, e in blocks]
    if any(e is None or not e[0].all() or not isinstance(e[1], RowArray)
           or not isinstance(e[3], RowArray) for e in extras):
        return None
    poses = extras[0][1].joined([e[1] for e in extras[1:]])
    window = extras[0][3].joined([e[3] for e in extras[1:]])
    if poses is None or window is None:
        return None
    branch = np.concatenate([e[2] for e in extras]) if len(extras) > 1 else extras[0][2]
    n = len(branch)
    blocks.clear()
    return np.ones(n, bool), poses, branch, window


__all__ = ["DEFAULT_DATE", "RIGID_TOL", "PointRecorder", "ProgramSpec", "ReadProgram",
           "RowArray", "WrittenProgram", "check_rigid"]
