"""KUKA KRL programs (.src + .dat): writer and reader.

Written layout (docs/formats.md 3.1)::

    NAME.src                                   NAME.dat
    &ACCESS RVP                                &ACCESS RVP
    &REL 1                                     &REL 1
    DEF NAME( )                                DEFDAT NAME
    ; blade 7                                  DECL E6AXIS XP1={A1 12.34568,...,A6 0.00000,
    ; ofpcomp: controller axes A1..A6 (deg)      E1 0.0,E2 0.0,E3 0.0,E4 0.0,E5 0.0,E6 0.0}
    BAS(#INITMOV,0)                            ...
    $BASE = BASE_DATA[1]                       ENDDAT
    $TOOL = TOOL_DATA[1]
    $APO.CPTP = 100
    BAS(#VEL_PTP,10)
    PTP XP1                                    <- approach, exact stop
    BAS(#VEL_PTP,20)
    PTP XP2 C_PTP                              <- path, approximated
    ...
    PTP XPn                                    <- last point, exact stop
    END

The joints are the controller's axis values A1..A6 in degrees (KUKA counts A2/A3 and the axis
directions its own way; mapping model joints to them is the caller's business, as for every
post-processor). KRL moves to axis-specific targets are PTP (LIN/CIRC need Cartesian targets),
so the path is joint-interpolated between the points -- for grinding points a millimetre apart
the TCP leaves the straight chord by a negligible sagitta -- and the speed is an axis speed in
percent (``joint_speed_pct``): **a TCP feed in mm/s cannot be expressed** and ``speed_mm_s`` is
not written (a warning says so). External axes E1..E6 are written as 0.0.

Cartesian programs (``ProgramSpec.positions == "cartesian"``, :func:`_write_cartesian`): E6POS
targets (the TCP in $BASE, ``S`` from the branch and ``T`` from the joints, conventions and
sources in :mod:`ofpcomp.post._cartesian`), ``$BASE`` / ``$TOOL`` FRAME literals from the cell,
PTP (with S and T) to the first point and to rapid points, ``LIN ... C_DIS`` at ``$VEL.CP`` (m/s)
on the cutting points. The reader reads both kinds of target (docs/formats.md 3.1).

Programs whose .src would exceed ``max_lines`` (default 1400, RoboDK's KRC4 figure) are split (at
a rapid link where one fits, ``ProgramSpec.pass_starts``) into
``NAME_001`` ... (.src + .dat each, self-contained frames and speeds) called by a main ``NAME``.
"""

from __future__ import annotations

import os
import re
from functools import partial
from pathlib import Path

import numpy as np

from ofpcomp.base import InputError
from ofpcomp.post._program import (PointRecorder, ProgramSpec, ReadProgram, RowArray,
    WrittenProgram)
from ofpcomp.post._cartesian import (MAX_DEG, MAX_MM, abc_to_pose, branch_of_kuka_status,
    check_branch_flip, kuka_status, kuka_turn, kuka_turn_windows, pose_to_abc)
from ofpcomp.post._common import (NAME_MAX_LEN, NUMBER, LineRecords, chunk_bounds, code_part,
    Fixed, choose, find_sibling, finish_program, fixed_strings, fixed_values, float_column,
    part_names, per_point, program_file, read_text, render_columns, sanitize_comment,
    split_text, writer_settings)

KEY = "kuka-krl"
SUFFIXES = (".src", ".SRC")
DAT_SUFFIXES = (".dat", ".DAT")
#: why a named .src must carry the program's name (notes/formats.md, KRL: the .src holds
#: ``DEF name( )`` and the .dat ``DEFDAT name``; the controller refuses a DEF that differs from the
#: file name)
FILE_IS_NAME = "KRL needs the .src/.dat file name to be the DEF name"
DESCRIPTION = ("KUKA KRL (.src + .dat): E6POS points, LIN at $VEL.CP with C_DIS (Cartesian), "
               "or E6AXIS points, PTP with C_PTP (joint)")
DEFAULT_DECIMALS = 5
#: .src lines per module before splitting (RoboDK's KRC4 MAX_LINES_X_PROG)
DEFAULT_MAX_LINES = 1400
#: BASE_DATA / TOOL_DATA indices of a KRC4 (0 = $NULLFRAME: world / flange)
BASE_RANGE = (0, 32)
TOOL_RANGE = (0, 16)
COMMENT_WIDTH = 80
_NOTE = "; ofpcomp: controller axes A1..A6 in degrees; PTP axis moves, speed in % of axis speed"


def _frame(var: str, table: str, number: int) -> str:
    return f"{var} = {table}[{number}]" if number > 0 else f"{var} = $NULLFRAME"


def _src(name: str, comments: list[str], body: list[str], moves: str = "") -> str:
    """A .src text: header, ``body`` lines, then ``moves`` (whole lines, each ending in
    ``\n``) and END."""
    head = ["&ACCESS RVP", "&REL 1", f"DEF {name}( )"] + [f"; {c}" for c in comments]
    return "\n".join(head + body) + "\n" + moves + "END\n"


def _dat(name: str, decls: str) -> str:
    return f"&ACCESS RVP\n&REL 1\nDEFDAT {name}\n{decls}ENDDAT\n"


def _made_once(make):
    """Two callables giving the .src and the .dat text of ``make() -> (src, dat)``, made once
    when the .src is written (its .dat is written next, :func:`_files`' order)."""
    held: list = []

    def src() -> str:
        held[:] = make()
        return held[0]

    def dat() -> str:
        text = held[1] if held else make()[1]
        held.clear()
        return text

    return src, dat


def _files(module, name: str, where: tuple[Path, str, str, str], comments: list[str],
           bounds: list[tuple[int, int]], warnings: list[str]) -> tuple[dict[Path, str], list[str]]:
    """The texts of every file (``module(name, start, end) -> (src, dat)`` per motion module;
    a main ``NAME`` calling ``NAME_001`` ... when split) and the program names."""
    folder, stem, suffix, dat_suffix = where
    texts: dict = {}
    if len(bounds) == 1:
        src, dat = module(name, *bounds[0])
        texts[folder / f"{stem}{suffix}"] = src
        texts[folder / f"{stem}{dat_suffix}"] = dat
        return texts, [name]
    subs = part_names(name, len(bounds), NAME_MAX_LEN[KEY])
    texts[folder / f"{stem}{suffix}"] = _src(name, comments, [f"{s}( )" for s in subs])
    texts[folder / f"{stem}{dat_suffix}"] = _dat(name, "")
    for (s, e), sub in zip(bounds, subs):  # made when written: one module's texts at a time
        texts[folder / f"{sub}{suffix}"], texts[folder / f"{sub}{dat_suffix}"] = _made_once(
            partial(module, sub, s, e))
    warnings.append(f"kuka-krl: {bounds[-1][1]} points split into {len(bounds)} modules of at "
                    f"most {max(e - s for s, e in bounds)} points, called by {name}")
    return texts, [name] + subs


def main_file(path, name: str = "") -> tuple[Path, str, str, str, list[str]]:
    """``(folder, file stem, suffix, program name, notes)`` of a program written to ``path``
    (:func:`ofpcomp.post._common.program_file`; InputError where the writer would refuse)."""
    return program_file(KEY, path, SUFFIXES, name, file_is_name=FILE_IS_NAME)


def write(joints_deg: np.ndarray, spec: ProgramSpec, path: str | os.PathLike) -> WrittenProgram:
    """Write a KRL program: ``NAME.src`` + ``NAME.dat`` (split into sub-modules past max_lines).

    Parameters
    ----------
    joints_deg
        (n, 6) float, controller axes A1..A6 in degrees.
    spec
        Program settings, see :class:`~ofpcomp.post._program.ProgramSpec` (``uframe`` -> BASE_DATA,
        ``utool`` -> TOOL_DATA, ``cnt`` -> $APO.CPTP, ``joint_speed_pct`` -> path PTP speed).
    path
        Main .src file or output folder.

    Returns
    -------
    WrittenProgram
    """
    q, decimals, max_lines = writer_settings(
        joints_deg, spec, controller="KRL", default_decimals=DEFAULT_DECIMALS,
        default_max_lines=DEFAULT_MAX_LINES, cartesian=True,
        frames=(("uframe (BASE_DATA)", spec.uframe, BASE_RANGE),
                ("utool (TOOL_DATA)", spec.utool, TOOL_RANGE)))
    if spec.positions == "cartesian":
        return _write_cartesian(q, spec, path, decimals, max_lines)
    n = len(q)
    warnings = [f"kuka-krl: path moves are PTP axis motions at {spec.joint_speed_pct}% axis "
                "speed; a TCP feed (speed_mm_s) cannot be expressed for axis targets and is not "
                "written"]

    folder, stem, suffix, name, notes = main_file(path, spec.name)
    warnings += notes
    dat_suffix = ".DAT" if suffix.isupper() else ".dat"
    comments = split_text(sanitize_comment(spec.comment, KEY, 3 * COMMENT_WIDTH), COMMENT_WIDTH)

    written = fixed_values(q, decimals)
    approx = "" if spec.cnt is None else " C_PTP"
    ends = np.full(n, approx, dtype=object)
    ends[0] = ends[-1] = ""

    def settings(first: bool) -> list[str]:
        lines = [_NOTE] + (["BAS(#INITMOV,0)"] if first else [])
        lines += [_frame("$BASE", "BASE_DATA", spec.uframe), _frame("$TOOL", "TOOL_DATA", spec.utool)]
        if spec.cnt is not None:
            lines.append(f"$APO.CPTP = {int(spec.cnt)}")
        return lines

    overhead = 4 + len(comments) + len(settings(True)) + 2   # header, DEF, END, 2 BAS speed lines
    bounds = chunk_bounds(n, max_lines - overhead, spec.pass_starts)
    decl_tpl = ("DECL E6AXIS XP%d={A1 %s,A2 %s,A3 %s,A4 %s,A5 %s,A6 %s,"
                "E1 0.0,E2 0.0,E3 0.0,E4 0.0,E5 0.0,E6 0.0}\n")

    def module(mod: str, s: int, e: int) -> tuple[str, str]:
        idx = np.arange(1, e - s + 1)
        moves = render_columns("PTP XP%d%s\n", [idx, ends[s:e]])
        body = settings(s == 0)
        joint_speed = f"BAS(#VEL_PTP,{spec.joint_speed_pct})\n"
        if s == 0:   # the approach move at its own speed
            body.append(f"BAS(#VEL_PTP,{spec.approach_speed_pct})")
            first = moves.index("\n") + 1
            moves = moves[:first] + joint_speed + moves[first:]
        else:
            moves = joint_speed + moves
        decls = render_columns(decl_tpl, [idx, Fixed(q[s:e], decimals)])
        return _src(mod, comments, body, moves), _dat(mod, decls)

    texts, programs = _files(module, name, (folder, stem, suffix, dat_suffix), comments, bounds,
                             warnings)
    return finish_program(KEY, name, texts, programs=programs, written=written,
                          bounds=bounds, decimals=decimals, warnings=warnings)


# ----------------------------------------------------------------------------------------------
# Cartesian writer

#: decimals of X, Y, Z (mm) in E6POS and FRAME literals: 1e-4 mm, far below the 0.001 mm the
#: read-back proof asks for; KRL REAL is a 32-bit float (KUKA System Software 8 programming
#: manual, "Data types"), which holds 1e-4 mm up to 2 m from the origin (ulp 1.2e-4 mm at 1.5 m)
MM_DECIMALS = 4
#: decimals of $VEL.CP (m/s): 1e-6 m/s = 0.001 mm/s
VEL_DECIMALS = 6
_CART_NOTE = ("; ofpcomp: E6POS = TCP in $BASE (mm; A,B,C deg, R = Rz(A) Ry(B) Rx(C)); S/T pin "
              "the configuration of PTP moves; LIN at $VEL.CP (m/s)")


def _frame_literal(T: np.ndarray, decimals: int) -> str:
    """``{FRAME: X ..,Y ..,Z ..,A ..,B ..,C ..}`` of a (4, 4) pose (the form RoboDK's KUKA KRC4
    post writes for $BASE / $TOOL)."""
    v = pose_to_abc(T)[0]
    mm = fixed_strings(v[:3], MM_DECIMALS)
    deg = fixed_strings(v[3:], decimals)
    return "{FRAME: " + ",".join(f"{k} {x}" for k, x in zip("XYZABC", mm + deg)) + "}"


def _frame_line(var: str, table: str, number: int, T: np.ndarray | None, decimals: int) -> str:
    if T is None:
        return _frame(var, table, number)
    return f"{var} = {_frame_literal(T, decimals)}"


def _first_of_runs(values: np.ndarray, active: np.ndarray) -> np.ndarray:
    """(k,) bool: ``active`` rows whose value differs from the previous active row's (the first
    active row is True): where a speed setting has to be written."""
    out = np.zeros(len(values), dtype=bool)
    idx = np.flatnonzero(active)
    if len(idx):
        v = values[idx]
        out[idx] = np.r_[True, v[1:] != v[:-1]]
    return out


def _write_cartesian(q: np.ndarray, spec: ProgramSpec, path, decimals: int,
                     max_lines: int) -> WrittenProgram:
    """The Cartesian program (``spec.positions == "cartesian"``): E6POS targets in $BASE,
    PTP (with S and T) to the first point and to rapid points, LIN ... C_DIS at $VEL.CP on the
    cutting points.

    Exact stops (no C_DIS): the first and last point, every PTP target and the point before it
    (a pass starts and ends where it is programmed), all points when ``cnt`` is None.
    ``$APO.CDIS = zone_mm`` (KSS: the approximation distance of C_DIS, mm).
    """
    n = len(q)
    branch = check_branch_flip(spec.branch, q, "KRL")
    status, turn = kuka_status(branch), kuka_turn(q)
    speed = per_point(spec.speed_mm_s, n, "speed_mm_s")
    if spec.cnt is not None and not (np.isfinite(spec.zone_mm) and 0 < spec.zone_mm <= 1000):
        raise InputError(f"KRL zone_mm ($APO.CDIS) must be in (0, 1000] mm, got {spec.zone_mm}")
    ptp = np.zeros(n, dtype=bool) if spec.rapid is None else np.asarray(spec.rapid, bool).copy()
    ptp[0] = True
    fine = ptp | np.r_[ptp[1:], True] | (spec.cnt is None)

    abc = pose_to_abc(spec.user_T_tcp)
    # the values as written, in place: the text of a written value is its text (fixed_strings
    # rounds to the same integer), so the text is made of them and no second (n, 6) is held
    abc[:, :3] = fixed_values(abc[:, :3], MM_DECIMALS)
    abc[:, 3:] = fixed_values(abc[:, 3:], decimals)
    written_abc = abc
    # the $VEL.CP text of every point, made once per distinct speed (a long path has few)
    distinct, inverse = np.unique(speed / 1000.0, return_inverse=True)
    cp = np.array(fixed_strings(distinct, VEL_DECIMALS), dtype=object)[inverse.ravel()]
    pct = np.where(np.arange(n) == 0, spec.approach_speed_pct, spec.joint_speed_pct)
    pct_s = np.array([str(int(v)) for v in (spec.approach_speed_pct, spec.joint_speed_pct)],
                     dtype=object)[(np.arange(n) > 0).astype(int)]

    folder, stem, suffix, name, notes = main_file(path, spec.name)
    warnings = list(notes)
    dat_suffix = ".DAT" if suffix.isupper() else ".dat"
    comments = split_text(sanitize_comment(spec.comment, KEY, 3 * COMMENT_WIDTH), COMMENT_WIDTH)

    def settings(first: bool) -> list[str]:
        lines = [_CART_NOTE] + (["BAS(#INITMOV,0)"] if first else [])
        lines += [_frame_line("$BASE", "BASE_DATA", spec.uframe, spec.base_T_user, decimals),
                  _frame_line("$TOOL", "TOOL_DATA", spec.utool, spec.flange_T_tcp, decimals)]
        if spec.cnt is not None:
            lines.append(f"$APO.CDIS = {spec.zone_mm:g}")
        return lines

    # lines per point: the motion, plus a speed setting where the speed of its kind changes
    cost = 1 + _first_of_runs(cp, ~ptp) + _first_of_runs(pct, ptp)
    overhead = 4 + len(comments) + len(settings(True)) + 2   # header, DEF, END; 1st settings
    bounds = chunk_bounds(n, max_lines - overhead, spec.pass_starts, cost=cost)
    decl_tpl = ("DECL E6POS XP%d={X %s,Y %s,Z %s,A %s,B %s,C %s,S %d,T %d,"
                "E1 0.0,E2 0.0,E3 0.0,E4 0.0,E5 0.0,E6 0.0}\n")

    def module(mod: str, s: int, e: int) -> tuple[str, str]:
        idx = np.arange(1, e - s + 1)
        lin = ~ptp[s:e]
        vel = np.where(_first_of_runs(cp[s:e], lin), "$VEL.CP = " + cp[s:e] + "\n", "")
        bas = np.where(_first_of_runs(pct[s:e], ~lin), "BAS(#VEL_PTP," + pct_s[s:e] + ")\n", "")
        kind = np.where(lin, "LIN", "PTP").astype(object)
        end = np.where(fine[s:e], "", " C_DIS").astype(object)
        moves = render_columns("%s%s%s XP%d%s\n", [vel, bas, kind, idx, end])
        decls = render_columns(decl_tpl, [idx, Fixed(abc[s:e, :3], MM_DECIMALS),   # this
                                          Fixed(abc[s:e, 3:], decimals), status[s:e],  # module's
                                          turn[s:e]])                                  # only
        return _src(mod, comments, settings(s == 0), moves), _dat(mod, decls)

    texts, programs = _files(module, name, (folder, stem, suffix, dat_suffix), comments, bounds,
                             warnings)
    return finish_program(KEY, name, texts, programs=programs, written=q, bounds=bounds,
                          decimals=decimals, warnings=warnings,
                          user_T_tcp=RowArray(abc_to_pose, [written_abc], (4, 4)),
                          branch=branch_of_kuka_status(status),
                          joint_window_deg=RowArray(kuka_turn_windows, [turn.astype(np.int8)],
                                                    (6, 2)))


# ----------------------------------------------------------------------------------------------
# reader

_DECL = re.compile(r"^\s*(?:DECL\s+)?(?:GLOBAL\s+)?(E6AXIS|AXIS|E6POS|POS|FRAME|FDAT|PDAT|LDAT)"
                   r"\s+(\w+)\s*=\s*\{(.*)\}\s*$", re.I)
_MOVE = re.compile(r"^(PTP|SPTP|LIN|SLIN|CIRC|SCIRC|SPL|LIN_REL|PTP_REL|CIRC_REL)\s+(.*)$", re.I)
_APPROX = re.compile(r"(?:\s+(?:C_PTP|C_DIS|C_VEL|C_ORI|C_SPL))+\s*$", re.I)
_CALL = re.compile(r"^([A-Za-z_]\w*)\s*\(\s*\)$")
_CONTROL = re.compile(r"^(IF|FOR|WHILE|LOOP|REPEAT|SWITCH|GOTO|ELSE|CASE)\b", re.I)
_CARTESIAN = {"E6POS", "POS", "FRAME"}
_KRL_WORDS = {"BAS", "WAIT", "HALT", "END", "DEF", "INTERRUPT", "TRIGGER"}
_NUMBER = re.compile(NUMBER)
_AGG_HEAD = re.compile(r"^\s*\{?\s*(?:\w+\s*:\s*)?")
_AGG_ITEM = re.compile(r"^([A-Za-z_]\w*)\s+(.+)$")
#: BAS(#...) settings read: PTP speed (%), CP speed (m/s: KSS BAS.SRC sets $VEL.CP from
#: #CP_PARAMS / #VEL_CP), BASE_DATA / TOOL_DATA numbers
_BAS = re.compile(r"^BAS\s*\(\s*#(VEL_PTP|PTP_PARAMS|CP_PARAMS|VEL_CP|BASE|TOOL)\s*,\s*("
                  + NUMBER + r")\s*\)$", re.I)
_BAS_KEYS = {"VEL_PTP": "ptp", "PTP_PARAMS": "ptp", "CP_PARAMS": "cp", "VEL_CP": "cp",
             "BASE": "base", "TOOL": "tool"}
_FRAME_SET = re.compile(r"^\$(BASE|TOOL)\s*=\s*(?:(BASE|TOOL)_DATA\s*\[\s*(\d{1,6})\s*\]|"
                        r"(\$NULLFRAME)|(\{.*\}))$", re.I)
_VEL_AXIS = re.compile(r"^\$VEL_AXIS\s*\[\s*\d\s*\]\s*=\s*(" + NUMBER + r")$", re.I)
_VEL_CP = re.compile(r"^\$VEL\.CP\s*=\s*(" + NUMBER + r")$", re.I)
_FDAT_ACT = re.compile(r"^FDAT_ACT\s*=\s*(\w+|\{.*\})$", re.I)
#: any assignment to $BASE / $TOOL (one :data:`_FRAME_SET` does not read is refused)
_FRAME_ANY = re.compile(r"^\$(BASE|TOOL)\s*=", re.I)
_STATUS = re.compile(r"^(?:(\d{1,6})|'B([01]{1,16})')$", re.I)
#: KUKA's global home positions ($config.dat, ``$H_POS``): not in a program's .dat
_HOME = re.compile(r"^XHOME\d*$", re.I)
#: first characters of the lines :data:`_BAS` or :data:`_FDAT_ACT` can match (a cheap test first)
_SETTING_STARTS = "bBfF"
#: largest PTP speed (%) and CP speed (m/s) read
MAX_PTP_PCT = 100.0
MAX_CP_M_S = 100.0
_POSE_KEYS = ("X", "Y", "Z", "A", "B", "C")
#: branch of every S bits 0..2 and joint windows of every T (looked up per point)
_S_BRANCH_ARRAY = branch_of_kuka_status(np.arange(8))
_S_BRANCH = _S_BRANCH_ARRAY.tolist()
_T_WINDOWS = kuka_turn_windows(np.arange(64))


def _turn_windows(turn: np.ndarray) -> np.ndarray:
    """Joint windows (k, 6, 2) of KUKA ``T`` values (k,) 0..63 (the table's rows)."""
    return _T_WINDOWS[np.asarray(turn, dtype=np.int64)]


def _strip_comment(line: str) -> str:
    """Code part of a KRL line (``;`` outside double quotes starts a comment)."""
    return code_part(line, ";").strip()


def _aggregate(text: str) -> dict[str, str]:
    """``{A1 1.0, A2 ...}`` / ``{AXIS: A1 1.0, ...}`` -> {"A1": "1.0", ...} (keys upper case)."""
    body = _AGG_HEAD.sub("", text.strip()).rstrip().rstrip("}")
    items: dict[str, str] = {}
    for part in body.split(","):
        part = part.strip()
        if not part:
            continue
        key, *value = part.split(None, 1)
        if value and key.isascii() and key.isidentifier():   # what _AGG_ITEM matches, quicker
            items[key.upper()] = value[0].strip()
            continue
        m = _AGG_ITEM.match(part)
        if m:
            items[m.group(1).upper()] = m.group(2).strip()
    return items


def _number(text: str, what: str, limit: float, unit: str, where: tuple[Path, int]) -> float:
    """A finite number ``|v| <= limit`` read from ``text``; InputError naming file and line."""
    v = float(text) if _NUMBER.fullmatch(text) else np.nan
    if not abs(v) <= limit:   # NaN, inf (1e400) and out of range
        raise InputError(f"{what} must be a finite number of {unit} within +-{limit:g}, got "
                         f"{text[:20]!r}", file=where[0], line=where[1])
    return v


def _axes(agg: dict[str, str], where: tuple[Path, int]) -> tuple[float, ...]:
    vals = []
    for k in ("A1", "A2", "A3", "A4", "A5", "A6"):
        v = agg.get(k)
        if v is None or not _NUMBER.fullmatch(v):
            raise InputError(f"axis value {k} missing or not a number (A1..A6 expected)",
                             file=where[0], line=where[1])
        vals.append(float(v))
    return tuple(vals)


def _status(agg: dict[str, str], key: str, where: tuple[Path, int]) -> int:
    """``S`` / ``T`` of a POS (``6`` or ``'B110'``), 0..63; -1 when absent."""
    text = agg.get(key)
    if text is None:
        return -1
    m = _STATUS.match(text)
    v = (int(m.group(1)) if m.group(1) else int(m.group(2), 2)) if m else -1
    if not 0 <= v <= 63:
        raise InputError(f"{key} must be a whole number 0..63 (or 'B...' bits), got "
                         f"{text[:20]!r}", file=where[0], line=where[1])
    return v


def _frame_matrices(v: np.ndarray) -> np.ndarray:
    """(k, 4, 4) poses of ``X, Y, Z, A, B, C`` rows (k, 6) (mm, deg): ``R = Rz(A) Ry(B) Rx(C)``
    (the line reader and the fast path alike, so both give the same bits)."""
    v = np.asarray(v, dtype=np.float64).reshape(-1, 6)
    r = np.deg2rad(v[:, 3:])
    c, s = np.cos(r), np.sin(r)
    ca, sa, cb, sb, cc, sc = c[:, 0], s[:, 0], c[:, 1], s[:, 1], c[:, 2], s[:, 2]
    T = np.zeros((len(v), 4, 4))
    T[:, 0, 0], T[:, 0, 1], T[:, 0, 2] = ca * cb, ca * sb * sc - sa * cc, ca * sb * cc + sa * sc
    T[:, 1, 0], T[:, 1, 1], T[:, 1, 2] = sa * cb, sa * sb * sc + ca * cc, sa * sb * cc - ca * sc
    T[:, 2, 0], T[:, 2, 1], T[:, 2, 2] = -sb, cb * sc, cb * cc
    T[:, :3, 3] = v[:, :3]
    T[:, 3, 3] = 1.0
    return T


def _pose(agg: dict[str, str], where: tuple[Path, int], rec: PointRecorder
          ) -> tuple[np.ndarray, int, int]:
    """(pose (4, 4), S, T) of a POS / E6POS / FRAME aggregate (S, T -1 when absent)."""
    missing = [k for k in _POSE_KEYS if k not in agg]
    if missing:
        raise InputError(f"Cartesian target without {', '.join(missing)} (X, Y, Z, A, B, C "
                         "expected; a partial target keeps the current values, which ofpcomp "
                         "does not follow)", file=where[0], line=where[1])
    v = [_number(agg[k], k, MAX_MM if k in "XYZ" else MAX_DEG, "mm" if k in "XYZ" else "deg",
                 where) for k in _POSE_KEYS]
    s, t = _status(agg, "S", where), _status(agg, "T", where)
    if s > 7 and "status_bits" not in rec.meta:
        rec.meta["status_bits"] = True
        rec.warnings.append(f"{where[0]}:{where[1]}: S {s} has bits above bit 2; only bits 0..2 "
                            "(overhead area, A3, A5) are read")
    return _frame_matrices(v)[0], s, t


_N = NUMBER
_E0 = r",E1 0\.0,E2 0\.0,E3 0\.0,E4 0\.0,E5 0\.0,E6 0\.0\}[ \t]*$"
#: a .dat declaration exactly as the writer lays it out (the fast path; any other line is read
#: by :data:`_DECL`): E6POS with S and T, and E6AXIS
_DAT_POS = re.compile(rf"^[ \t]*DECL E6POS ([A-Z][A-Z0-9_]*)=\{{X ({_N}),Y ({_N}),Z ({_N}),"
                      rf"A ({_N}),B ({_N}),C ({_N}),S (\d{{1,6}}),T (\d{{1,6}})" + _E0, re.M)
_DAT_AXIS = re.compile(rf"^[ \t]*DECL E6AXIS ([A-Z][A-Z0-9_]*)=\{{A1 ({_N}),A2 ({_N}),"
                       rf"A3 ({_N}),A4 ({_N}),A5 ({_N}),A6 ({_N})" + _E0, re.M)
#: a .src line the fast path reads (motion to a declared point, CP or PTP speed); any other line
#: takes the line reader
_SRC_PLAIN = re.compile(rf"^[ \t]*(?:(LIN|PTP) ([A-Z][A-Z0-9_]*)( C_DIS| C_PTP)?|"
                        rf"\$VEL\.CP = ({_N})|BAS\(#VEL_PTP,({_N})\))[ \t]*$", re.M)


class _Decls:
    """The declarations of a .dat by name (upper case): ``(type, aggregate, line)`` as the
    line reader gives them (``get``, ``in``, ``[]``), and the lines in the writer's layout
    (:data:`_DAT_POS`, :data:`_DAT_AXIS`) also as arrays (``rows``, ``cart``, ``values``,
    ``status``, ``turn``) for the fast path; their aggregates are made only when asked for."""

    def __init__(self, path: Path | None):
        self.general: dict[str, tuple[str, dict[str, str], int]] = {}
        self._row: dict[str, int] = {}
        self.cart = np.zeros(0, bool)
        self.values = np.zeros((0, 6))          # X..C (E6POS) or A1..A6 (E6AXIS)
        self.status = self.turn = np.zeros(0, np.int64)
        self.line = np.zeros(0, np.int64)       # 0-based
        self._lines: list[str] = []
        if path is None:
            return
        self._lines = lines = read_text(path)
        pos = LineRecords(_DAT_POS, lines)
        axis = LineRecords(_DAT_AXIS, lines, pos.others)
        names = pos.groups[0] + axis.groups[0]
        for i in axis.others:
            m = _DECL.match(_strip_comment(lines[i]))
            if m:
                self.general[m.group(2).upper()] = (m.group(1).upper(), _aggregate(m.group(3)),
                                                    i + 1)
        if len(set(names)) != len(names) or not self.general.keys().isdisjoint(names):
            self.general = _general_decls(lines)   # a name declared twice: the last one counts
            return
        self._row = dict(zip(names, range(len(names))))
        self.cart = np.r_[np.ones(len(pos), bool), np.zeros(len(axis), bool)]
        self.values = np.column_stack([float_column(pos.groups[1 + j] + axis.groups[1 + j])
                                       for j in range(6)]) if names else self.values
        self.status = np.r_[np.array(pos.groups[7], dtype=np.int64).reshape(-1),
                            np.zeros(len(axis), np.int64)]
        self.turn = np.r_[np.array(pos.groups[8], dtype=np.int64).reshape(-1),
                          np.zeros(len(axis), np.int64)]
        self.line = np.r_[pos.index, axis.index]

    def get(self, name: str) -> tuple[str, dict[str, str], int] | None:
        """``(type, aggregate, 1-based line)`` of a declared name (upper case), else None."""
        if name in self.general:
            return self.general[name]
        row = self._row.get(name)
        if row is None:
            return None
        i = int(self.line[row])
        m = _DECL.match(_strip_comment(self._lines[i]))
        return m.group(1).upper(), _aggregate(m.group(3)), i + 1

    def __contains__(self, name: str) -> bool:
        return name in self.general or name in self._row

    def __getitem__(self, name: str) -> tuple[str, dict[str, str], int]:
        return self.get(name)

    def rows(self, names: list) -> np.ndarray:
        """(k,) int rows of the fast-path declarations ``names`` (-1: not among them)."""
        return np.fromiter(map(self._row.get, names, [-1] * len(names)), dtype=np.int64,
                           count=len(names))


def _general_decls(lines: list[str]) -> dict[str, tuple[str, dict[str, str], int]]:
    """Every declaration of a .dat's ``lines`` by the line reader (the last of a name counts)."""
    decls: dict[str, tuple[str, dict[str, str], int]] = {}
    for i, ln in enumerate(lines):
        m = _DECL.match(_strip_comment(ln))
        if m:
            decls[m.group(2).upper()] = (m.group(1).upper(), _aggregate(m.group(3)), i + 1)
    return decls


class _SrcLines:
    """The fast-path lines of a .src (:data:`_SRC_PLAIN`) as arrays: ``index`` (k,) 0-based
    lines, ``kind`` (k,) int (0 LIN, 1 PTP, 2 $VEL.CP, 3 BAS(#VEL_PTP)), ``names`` (k,) target
    names (None on speed lines), ``fine`` (k,) bool (no C_DIS / C_PTP), ``value`` (k,) the
    speed set (NaN on motions); ``others`` the other lines (0-based)."""

    def __init__(self, lines: list[str]):
        rec = LineRecords(_SRC_PLAIN, lines)
        self.index, self.others = rec.index, rec.others
        move, self.names, approx, cp, ptp = rec.groups
        move, cp, ptp = (np.array(g, dtype=object) for g in (move, cp, ptp))
        self.kind = np.select([move == "LIN", move == "PTP", cp != None],  # noqa: E711
                              [0, 1, 2], 3).astype(np.int8)
        self.fine = np.array(approx, dtype=object) == None  # noqa: E711
        self.value = np.full(len(rec), np.nan)
        for k, col in ((2, cp), (3, ptp)):
            at = self.kind == k
            self.value[at] = float_column(col[at].tolist())


def _unsupported(path: Path, line: int, what: str) -> InputError:
    return InputError(f"{what} is not supported (ofpcomp reads PTP / LIN to absolute axis or "
                      "Cartesian targets)", file=path, line=line)


def _set_number(state: dict, key: str, number: int) -> None:
    """BASE_DATA / TOOL_DATA number ``number``: no matrix (the table is on the controller),
    except 0 = $NULLFRAME (KSS BAS.SRC: BAS(#BASE, 0) / #TOOL sets $NULLFRAME): identity."""
    state[key], state[key + "_T"] = number, (np.eye(4) if number == 0 else None)


def _set_frame(state: dict, m: re.Match, where: tuple[Path, int], rec: PointRecorder) -> None:
    """``$BASE`` / ``$TOOL`` = ``BASE_DATA[n]`` (number, no matrix), ``$NULLFRAME`` (0,
    identity) or a FRAME literal (matrix, no number)."""
    key = m.group(1).lower()
    if m.group(3):
        _set_number(state, key, int(m.group(3)))
    elif m.group(4):
        state[key], state[key + "_T"] = 0, np.eye(4)
    else:
        agg = _aggregate(m.group(5))
        if "X" not in agg and "A1" in agg:
            raise InputError(f"${key.upper()} must be a FRAME (X, Y, Z, A, B, C)", file=where[0],
                             line=where[1])
        state[key], state[key + "_T"] = None, _pose(agg, where, rec)[0]


def _same_frames(now: tuple, first: tuple) -> bool:
    """Two ``(base, base_T, tool, tool_T)`` are the same (numbers equal, matrices equal)."""
    return all((a is None and b is None) or (a is not None and b is not None
                                             and np.array_equal(a, b))
               for a, b in zip(now, first))


def _check_frames(state: dict, rec: PointRecorder, where: tuple[Path, int]) -> None:
    """The first Cartesian point's frames are the program's; a change later is refused."""
    now = (state["base"], state["base_T"], state["tool"], state["tool_T"])
    first = rec.meta.setdefault("cart_frames", now + where)
    if not _same_frames(now, first[:4]):
        raise InputError(f"$BASE or $TOOL changes between Cartesian points (the first at "
                         f"{first[4].name}:{first[5]}): one base and tool per program is "
                         "supported (not yet a change between motion points)",
                         file=where[0], line=where[1])


def _read_src(path: Path, rec: PointRecorder, stack: list[Path]) -> str:
    real = path.resolve()
    if real in stack:
        raise InputError(f"call cycle: {' -> '.join(p.name for p in stack + [real])}", file=path)
    lines = read_text(path)
    fidx = rec.file_index(path)
    dat_path = find_sibling(path.parent, path.stem, DAT_SUFFIXES)
    decls = _Decls(dat_path)
    plain = _SrcLines(lines)
    # a routine's body: (line, code) of the lines the line reader takes, (None, (a, b)) for a
    # run of fast-path lines a..b-1 of ``plain`` between them
    routines: dict[str, list[tuple[int | None, str | tuple[int, int]]]] = {}
    order: list[str] = []
    current: str | None = None
    done = 0

    def take_run(upto: int) -> None:
        """The fast-path lines before 0-based line ``upto`` go to the current routine."""
        nonlocal done
        b = int(np.searchsorted(plain.index, upto))
        if b > done:
            if current is None:
                i = int(plain.index[done])
                raise InputError(f"code outside DEF ... END: {lines[i].strip()[:30]!r}",
                                 file=path, line=i + 1)
            routines[current].append((None, (done, b)))
            done = b

    for i in plain.others:
        take_run(i)
        code = _strip_comment(lines[i])
        if not code or code.startswith("&"):
            continue
        dm = re.match(r"^(?:GLOBAL\s+)?DEF\s+(\w+)\s*\(", code, re.I)
        if dm:
            current = dm.group(1).upper()
            routines[current] = []
            order.append(current)
            continue
        if re.fullmatch(r"END", code, re.I):
            current = None
            continue
        if current is None:
            if re.match(r"^DEFDAT\b", code, re.I):
                raise InputError("this is a KRL data list (.dat); read its .src", file=path,
                                 line=i + 1)
            raise InputError(f"code outside DEF ... END: {code[:30]!r}", file=path, line=i + 1)
        routines[current].append((i + 1, code))
    take_run(len(lines))
    if not order:
        raise InputError("not a KRL program: no 'DEF name( )'", file=path)
    state = rec.meta.setdefault("state", {"ptp": np.nan, "cp": np.nan, "base": None,
                                          "tool": None, "base_T": None, "tool_T": None})

    def setting(code: str, where: tuple[Path, int]) -> bool:
        """Apply a speed or frame setting; False if ``code`` is none."""
        m = _BAS.match(code) if code[:1] in _SETTING_STARTS else None
        if m:
            key = _BAS_KEYS[m.group(1).upper()]
            if key == "ptp":
                state[key] = _number(m.group(2), "PTP speed", MAX_PTP_PCT, "%", where)
            elif key == "cp":
                state[key] = _number(m.group(2), "CP speed", MAX_CP_M_S, "m/s", where)
            else:
                _set_number(state, key, int(_number(m.group(2), f"{key.upper()}_DATA number",
                                                    1e6, "", where)))
            return True
        if code[:1] == "$":
            m = _FRAME_SET.match(code)
            if m:
                _set_frame(state, m, where, rec)
                return True
            if _FRAME_ANY.match(code):
                raise InputError(f"{code[:40]!r}: ofpcomp reads $BASE / $TOOL = BASE_DATA[n] / "
                                 "TOOL_DATA[n], $NULLFRAME or a FRAME literal {X, Y, Z, A, B, C} "
                                 "(not an expression)", file=where[0], line=where[1])
            m = _VEL_AXIS.match(code)
            if m:
                state["ptp"] = _number(m.group(1), "$VEL_AXIS", MAX_PTP_PCT, "%", where)
                return True
            m = _VEL_CP.match(code)
            if m:
                state["cp"] = _number(m.group(1), "$VEL.CP", MAX_CP_M_S, "m/s", where)
                return True
        m = _FDAT_ACT.match(code) if code[:1] in _SETTING_STARTS else None
        if m and (m.group(1).startswith("{") or m.group(1).upper() in decls):
            agg = (_aggregate(m.group(1)) if m.group(1).startswith("{")
                   else decls[m.group(1).upper()][1])
            for k, s in (("TOOL_NO", "tool"), ("BASE_NO", "base")):
                if k in agg and re.fullmatch(r"\d{1,6}", agg[k]):
                    _set_number(state, s, int(agg[k]))
            return True
        return False

    def motion(kind: str, args: str, line: int) -> None:
        target = _APPROX.sub("", args).strip()
        fine = _APPROX.search(args) is None
        if kind in ("CIRC", "SCIRC", "LIN_REL", "CIRC_REL", "PTP_REL"):
            raise _unsupported(path, line, f"{kind} motion")
        where = (path, line)
        if target.startswith("{"):
            kind_of, agg = ("POS" if "X" in _aggregate(target) else "AXIS"), _aggregate(target)
        else:
            decl = decls.get(target.upper())
            if decl is None and target.upper() in ("$AXIS_ACT", "$POS_ACT"):
                rec.warnings.append(f"{path}:{line}: {kind} {target} moves to where the robot "
                                    "is (RoboDK writes it to skip the BCO run): not a point")
                return
            if decl is None:
                if _HOME.match(target):
                    rec.warnings.append(f"{path}:{line}: {target} is KUKA's global home "
                                        "position ($config.dat), not in the program's .dat: "
                                        "this motion is not read")
                    return
                raise InputError(f"{target} is not declared in "
                                 f"{dat_path.name if dat_path else path.stem + '.dat'}",
                                 file=path, line=line)
            kind_of, agg, dline = decl
            if kind_of not in _CARTESIAN | {"AXIS", "E6AXIS"}:
                raise InputError(f"{target} is a {kind_of}, not a position", file=path, line=line)
            where = (dat_path, dline)
        if rec.meta.get("frames") is None:
            rec.meta["frames"] = (state["base"], state["tool"])
            rec.meta["frames_T"] = (None, state["base_T"], None, state["tool_T"])
        ptp = kind in ("PTP", "SPTP")
        speed, unit = (state["ptp"], "%") if ptp else (state["cp"] * 1000.0, "mm/s")
        if kind_of in _CARTESIAN:
            pose, s, t = _pose(agg, where, rec)
            _check_frames(state, rec, (path, line))
            rec.add(None, speed, unit, fine, kind, fidx, line, pose=pose,
                    branch=_S_BRANCH[s & 7] if s >= 0 else -1,
                    window=_T_WINDOWS[t] if t >= 0 else None)
        else:
            rec.add(_axes(agg, where), speed, unit, fine, kind, fidx, line)

    def statement(line: int, code: str, depth: int) -> None:
        if setting(code, (path, line)):
            return
        mv = _MOVE.match(code)
        if mv:
            motion(mv.group(1).upper(), mv.group(2), line)
            return
        cm = _CALL.match(code)
        if cm and cm.group(1).upper() not in _KRL_WORDS:
            callee = cm.group(1).upper()
            if callee in routines:
                run(callee, depth + 1)
                return
            other = find_sibling(path.parent, cm.group(1), SUFFIXES)
            if other is None:
                rec.warnings.append(f"{path}:{line}: {cm.group(1)}( ): "
                                    f"{cm.group(1)}.src is not beside the program; its "
                                    "motions are not read")
            else:
                _read_src(other, rec, stack + [real])
            return
        if _CONTROL.match(code) and "control" not in rec.meta:
            rec.meta["control"] = True
            rec.warnings.append(f"{path}:{line}: control flow is not interpreted; motions "
                                "are read in file order")

    def fast_run(a: int, b: int) -> bool:
        """Lines a..b-1 of ``plain`` all at once; False (nothing done) where one needs the line
        reader: a target not declared in the writer's layout, a value out of range, a
        warning to give, frames that change (the line reader then says what is wrong)."""
        kind, val = plain.kind[a:b], plain.value[a:b]
        cp_set, ptp_set = kind == 2, kind == 3
        if not (np.abs(val[cp_set]) <= MAX_CP_M_S).all() or not (
                np.abs(val[ptp_set]) <= MAX_PTP_PCT).all():
            return False
        mot = np.flatnonzero(kind <= 1)
        rows = decls.rows(plain.names[a:b])[mot]
        if (rows < 0).any():
            return False
        cart = decls.cart[rows]
        c_rows = rows[cart]
        v, st, tu = decls.values[c_rows], decls.status[c_rows], decls.turn[c_rows]
        if not ((np.abs(v[:, :3]) <= MAX_MM).all() and (np.abs(v[:, 3:]) <= MAX_DEG).all()
                and (st <= 63).all() and (tu <= 63).all()):
            return False
        if (st > 7).any() and "status_bits" not in rec.meta:
            return False
        now = (state["base"], state["base_T"], state["tool"], state["tool_T"])
        if cart.any() and "cart_frames" in rec.meta and not _same_frames(
                now, rec.meta["cart_frames"][:4]):
            return False
        lines_1 = plain.index[a:b][mot] + 1
        if len(mot) and rec.meta.get("frames") is None:
            rec.meta["frames"] = (state["base"], state["tool"])
            rec.meta["frames_T"] = (None, state["base_T"], None, state["tool_T"])
        if cart.any():
            rec.meta.setdefault("cart_frames", now + (path, int(lines_1[np.argmax(cart)])))
        at = np.arange(b - a)
        speeds = {}
        for key, isset in (("cp", cp_set), ("ptp", ptp_set)):
            last = np.maximum.accumulate(np.where(isset, at, -1))
            speeds[key] = np.where(last >= 0, val[np.maximum(last, 0)], state[key])[mot]
            if isset.any():
                state[key] = float(val[np.flatnonzero(isset)[-1]])
        if not len(mot):
            return True
        ptp = kind[mot] == 1
        joints, poses, branch, window = None, None, None, None
        if cart.all():   # kept as read (6 numbers and the T bits a point), made by rows
            poses = RowArray(_frame_matrices, [v], (4, 4))
            branch = _S_BRANCH_ARRAY[st & 7]
            window = RowArray(_turn_windows, [tu.astype(np.int8)], (6, 2))
        else:
            joints = np.full((len(mot), 6), np.nan)
            joints[~cart] = decls.values[rows[~cart]]
        if cart.any() and not cart.all():
            poses = np.full((len(mot), 4, 4), np.nan)
            poses[cart] = _frame_matrices(v)
            branch = np.full(len(mot), -1, np.int64)
            branch[cart] = _S_BRANCH_ARRAY[st & 7]
            window = np.full((len(mot), 6, 2), np.nan)
            window[cart] = _T_WINDOWS[tu]
        rec.add_many(joints, np.where(ptp, speeds["ptp"], speeds["cp"] * 1000.0),
                     choose(ptp, "%", "mm/s"), plain.fine[a:b][mot], choose(ptp, "PTP", "LIN"),
                     fidx, lines_1, poses=poses, cartesian=cart, branch=branch, window=window)
        return True

    def run(routine: str, depth: int) -> None:
        if depth > 50:
            raise InputError(f"routine calls nested too deeply at {routine}", file=path)
        for line, code in routines[routine]:
            if line is not None:
                statement(line, code, depth)
            elif not fast_run(*code):
                for i in plain.index[code[0]:code[1]].tolist():
                    statement(i + 1, lines[i].strip(), depth)

    run(order[0], 0)
    return order[0]


def read(path: str | os.PathLike) -> ReadProgram:
    """Read a KRL program (.src with its .dat; a .dat path reads the .src beside it).

    Calls of routines without arguments (``NAME_001( )``) are followed into local DEFs and into
    ``NAME_001.src`` beside the file. Targets: E6AXIS / AXIS (joints) and E6POS / POS / FRAME
    (Cartesian: pose in $BASE, ``S`` -> ``branch``, ``T`` -> ``joint_window_deg``), declared in
    the .dat or inline. ``$BASE`` / ``$TOOL``: ``BASE_DATA[n]`` / ``TOOL_DATA[n]`` and
    ``BAS(#BASE, n)`` / FDAT give the numbers only (the tables live on the controller);
    ``$NULLFRAME`` and FRAME literals give the matrix.

    Parameters
    ----------
    path
        The .src (or .dat) file.

    Returns
    -------
    ReadProgram
        ``joints_deg`` (n, 6) axes A1..A6 in degrees (NaN rows at Cartesian targets); PTP speeds
        in % (``speed_unit`` ``%``), CP speeds ($VEL.CP) in mm/s; ``uframe``/``utool`` =
        BASE/TOOL numbers active at the first point; ``base_T_user`` / ``flange_T_tcp`` the
        matrices of the first Cartesian point (else of the first point) when the program gives
        them.
    """
    p = Path(path)
    if p.suffix.lower() == ".dat":
        src = find_sibling(p.parent, p.stem, SUFFIXES)
        if src is None:
            raise InputError("no .src beside this .dat", file=p)
        p = src
    rec = PointRecorder()
    name = _read_src(p, rec, [])
    base, tool = rec.meta.get("frames") or (None, None)
    frames = rec.meta.get("cart_frames") or rec.meta.get("frames_T") or (None,) * 4
    real_name = next((m.group(1) for m in (re.match(r"^\s*(?:GLOBAL\s+)?DEF\s+(\w+)", ln, re.I)
                                           for ln in read_text(p)) if m), name)
    return rec.build(KEY, real_name, p, uframe=base, utool=tool, base_T_user=frames[1],
                     flange_T_tcp=frames[3])
