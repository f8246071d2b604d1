"""ABB RAPID modules (.mod): the reader (docs/formats.md 3.2). It reads MoveAbsJ, MoveL and MoveJ
with the data (jointtarget, robtarget, speeddata, zonedata, tooldata, wobjdata) of the modules it
reads; the layout the writer (:mod:`ofpcomp.post._abb_rapid`) makes is read in one pass per file,
any other line by the line reader, which names file and line."""

from __future__ import annotations

import functools
import math
import os
import re
from pathlib import Path

import numpy as np

from ofpcomp.base import InputError
from ofpcomp.post._program import PointRecorder, ReadProgram, RowArray
from ofpcomp.post._cartesian import (MAX_MM, QUAT_NORM_TOL, abb_quadrant_windows,
    branch_of_abb_cfx, quaternion_to_rotation)
from ofpcomp.post._common import (NUMBER, LineRecords, choose, code_part, float_column,
    read_text)

KEY = "abb-rapid"
#: the suffix of a module's routine (``<module>_path``; the writer's, the entry the reader looks for)
ROUTINE_SUFFIX = "_path"
#: predefined speeddata v<N> (mm/s)
SPEEDS = (5, 10, 20, 30, 40, 50, 60, 80, 100, 150, 200, 300, 400, 500, 600, 800, 1000, 1500,
          2000, 2500, 3000, 4000, 5000, 6000, 7000)

_HEADER = re.compile(r"^(?:LOCAL\s+)?(MODULE|ENDMODULE|PROC|ENDPROC|FUNC|ENDFUNC|TRAP|ENDTRAP)\b"
                     r"\s*(\w*)", re.I)
_CONTROL = re.compile(r"^(IF|ELSEIF|ELSE|ENDIF|FOR|ENDFOR|WHILE|ENDWHILE|TEST|CASE|DEFAULT|"
                      r"ENDTEST|ERROR|UNDO|BACKWARD)\b", re.I)
_DATA = re.compile(r"^(?:LOCAL\s+|TASK\s+)?(CONST|VAR|PERS)\s+(\w+)\s+(\w+)\s*(\{[^}]*\})?\s*"
                   r"(?::=\s*(.*))?$", re.I | re.S)
_JT = re.compile(rf"^\[\s*\[\s*({NUMBER}(?:\s*,\s*{NUMBER}){{5}})\s*\]\s*,\s*\[[^\]]*\]\s*\]$")
_CART_MOVES = re.compile(r"^(Move[LJC]\w*|Trigg[LJC]\w*|Search[LC]\w*|Arc[LC]\w*|Cap[LC]\w*)\b",
                         re.I)


_OPTIONAL_ARG = re.compile(r"\\\w+(?::=[^\\]*)?")
_SPACES = re.compile(r"\s+")
_V_ARG = re.compile(rf"\\V\s*:=\s*({NUMBER})", re.I)
_SPEED_NAME = re.compile(r"v(\d+)", re.I)


def _code(line: str) -> str:
    """A RAPID line without its ``!`` comment (``!`` inside a string does not count)."""
    return code_part(line, "!")


def _split_args(text: str) -> list[str]:
    if not any(ch in text for ch in "[]()"):        # no nesting: every comma separates
        return [part.strip() for part in text.split(",")]
    parts, depth, cur = [], 0, []
    for ch in text:
        if ch in "[(":
            depth += 1
        elif ch in "])":
            depth -= 1
        if ch == "," and depth == 0:
            parts.append("".join(cur).strip())
            cur = []
        else:
            cur.append(ch)
    parts.append("".join(cur).strip())
    return parts


def _declaration(raw: str) -> tuple[str, str]:
    """``(type, value)`` of a one-line data declaration as the line parser reads it."""
    d = _DATA.match(_code(raw).strip().split(";", 1)[0].strip())
    return d.group(2).lower(), (d.group(5) or "").strip()


class _Lines:
    """A module file's lines for the rare lookups after its fast parse (a declaration or a move
    the line reader takes): read again when first asked (a long program's lines are not held
    through the read), refused if the file changed since it was parsed."""

    def __init__(self, path: Path, lines: list[str]):
        self.path = path
        self._stat = _stamp(path)
        self._lines: list[str] | None = None
        self.count = len(lines)

    def __getitem__(self, i: int) -> str:
        if self._lines is None:
            lines = read_text(self.path)
            if _stamp(self.path) != self._stat or len(lines) != self.count:
                raise InputError("the file changed while it was read", file=self.path)
            self._lines = lines
        return self._lines[i]


def _stamp(path: Path) -> tuple[int, int]:
    st = path.stat()
    return st.st_size, st.st_mtime_ns


class _Codes:
    """A column of strings as ``codes`` (k,) int into ``table`` (its distinct strings, in
    order of first appearance): a long module's moves name few speeds, zones, tools."""

    def __init__(self, strings: list[str]):
        at = dict.fromkeys(strings)
        self.table = list(at)
        at = {t: i for i, t in enumerate(self.table)}
        self.codes = np.fromiter(map(at.__getitem__, strings),
                                 np.int16 if len(at) < 2 ** 15 else np.int32, count=len(strings))

    def distinct(self, a: int, b: int) -> list[str]:
        """The distinct strings of rows a..b-1."""
        return [self.table[c] for c in np.unique(self.codes[a:b]).tolist()]

    def mapped(self, a: int, b: int, value: dict, dtype) -> np.ndarray:
        """(b - a,) ``value[string]`` of rows a..b-1 (``value`` holds every string there)."""
        lut = np.array([value.get(t, 0) for t in self.table], dtype=dtype)
        return lut[self.codes[a:b]]

    def same(self, a: int, b: int) -> bool:
        """Rows a..b-1 hold one string."""
        return bool((self.codes[a:b] == self.codes[a]).all())


class _ModuleData:
    """A module's data by name (upper case): ``(type, value, line)`` as the line parser gives
    it (``in``, ``[]``, ``get``); robtargets in the writer's layout (:data:`_RT_PLAIN`) also as
    arrays for the fast path (``values`` (m, 7) x, y, z, q1..q4, ``cf`` (m, 4) cf1, cf4, cf6,
    cfx, their names sorted for look-ups), their entries made only when asked for."""

    def __init__(self) -> None:
        self.general: dict[str, tuple[str, str, int]] = {}
        self._lines: _Lines | None = None
        self._order = np.zeros(0, np.int32)        # the rows of the names, sorted
        self.names = np.zeros(0, str)              # (m,) the names by row
        self.line = np.zeros(0, np.int64)
        self.values = np.zeros((0, 7))
        self.cf = np.zeros((0, 4), np.int32)

    def __setitem__(self, name: str, entry: tuple[str, str, int]) -> None:
        self.general[name] = entry

    def _row(self, name: str) -> int:
        i = int(np.searchsorted(self.names, name, sorter=self._order))
        if i >= len(self.names):
            return -1
        r = int(self._order[i])
        return r if self.names[r] == name else -1

    def __contains__(self, name: str) -> bool:
        return name in self.general or self._row(name) >= 0

    def __getitem__(self, name: str) -> tuple[str, str, int]:
        if name in self.general:
            return self.general[name]
        r = self._row(name)
        if r < 0:
            raise KeyError(name)
        i = int(self.line[r])
        return _declaration(self._lines[i]) + (i + 1,)

    def get(self, name: str, default=None):
        return self[name] if name in self else default

    def add_plain(self, targets: LineRecords, lines: _Lines) -> dict[str, int] | None:
        """Take the plain robtargets: their rows by name (for the caller's look-ups, not
        kept); None if a name is declared twice (the line parser then keeps the last, in file
        order)."""
        names = list(map(str.upper, targets.groups[0]))
        row = dict(zip(names, range(len(names))))
        if len(row) != len(names) or not self.general.keys().isdisjoint(names):
            return None
        # a long program's modules are all held through the read: their arrays kept small
        self._lines, self.line = lines, targets.index.astype(np.int32)
        if names:
            self.names = np.array(names)
            self._order = np.argsort(self.names, kind="stable").astype(np.int32)
            self.values = np.column_stack([float_column(targets.groups[1 + j])
                                           for j in range(7)])
            self.cf = np.column_stack([np.fromiter(map(int, targets.groups[8 + j]), np.int32,
                                                   count=len(names)) for j in range(4)])
        return row


class _PlainMoves:
    """The moves of a module in the writer's layout (:data:`_MOVE_PLAIN`) as columns:
    ``index`` (k,) 0-based lines, ``movel`` (k,) bool (MoveL, else MoveJ), ``rows`` (k,) int
    their targets' rows among the module's plain robtargets (-1: another target), ``speed``,
    ``zone``, ``tool``, ``wobj`` (:class:`_Codes`)."""

    def __init__(self, moves: LineRecords | None, lines: _Lines | None = None,
                 row: dict[str, int] | None = None):
        self._lines = lines
        if moves is None:
            moves = LineRecords(_MOVE_PLAIN, [])
        self.index = moves.index.astype(np.int32)
        word, target, speed, zone, tool, wobj = moves.groups
        self.movel = np.array(word, dtype=object) == "MoveL"
        row = row or {}
        self.rows = np.fromiter(map(row.get, map(str.upper, target), [-1] * len(target)),
                                dtype=np.int32, count=len(target))
        self.speed, self.zone, self.tool, self.wobj = map(_Codes, (speed, zone, tool, wobj))

    def statement(self, k: int) -> tuple[int, str]:
        """``(line, statement)`` of move k as the line parser gives it."""
        i = int(self.index[k])
        return i + 1, _code(self._lines[i]).strip().split(";", 1)[0].strip()


class _Module:
    """A RAPID module: its name, data declarations (:class:`_ModuleData`) and routines, each a
    list of ``(line, statement)`` and, for a run of moves in the writer's layout
    (:data:`_MOVE_PLAIN`), ``(None, (a, b))``: moves a..b-1 of :attr:`moves`."""

    def __init__(self, path: Path):
        self.path = path
        self.name = ""
        self.data = _ModuleData()
        self.procs: dict[str, list[tuple[int | None, str | tuple[int, int]]]] = {}
        self.order: list[str] = []
        self.moves = _PlainMoves(None)
        lines = read_text(path)
        if not self._parse_fast(lines):
            self.name, self.data, self.procs, self.order = "", _ModuleData(), {}, []
            self.moves = _PlainMoves(None)
            self._parse(lines, range(len(lines)))
            self._finish()

    def _parse_fast(self, lines: list[str]) -> bool:
        """Robtarget declarations and moves in the writer's layout in one pass each, the other
        lines by :meth:`_parse`; False (the caller parses every line) where that would not be
        what the line parser does: an S4C header, a name declared twice, a plain line inside
        an open statement or a move outside a routine. What is kept of the plain lines is
        arrays (numbers, codes, rows), not their text."""
        if lines and lines[0].strip() == "%%%":
            return False
        targets = LineRecords(_RT_PLAIN, lines)
        moves = LineRecords(_MOVE_PLAIN, lines, targets.others)
        state = {"current": None, "buf": "", "start": 0}
        done, prev = 0, -1
        for i in moves.others + [len(lines)]:
            inside = sum(int(np.searchsorted(r.index, i) - np.searchsorted(r.index, prev, "right"))
                         for r in (targets, moves))
            if state["buf"] and inside:
                return False                      # a plain line continues an open statement
            b = int(np.searchsorted(moves.index, i))
            if b > done:
                if state["current"] is None:
                    return False                  # moves outside a routine: the line parser
                self.procs[state["current"]].append((None, (done, b)))
                done = b
            if i < len(lines):
                self._parse(lines, [i], state)
            prev = i
        kept = _Lines(self.path, lines)
        row = self.data.add_plain(targets, kept)
        if row is None:
            return False
        self.moves = _PlainMoves(moves, kept, row)
        self._finish()
        return True

    def _parse(self, lines: list[str], indices, state: dict | None = None) -> None:
        """The line parser over ``lines[i]`` for ``i`` in ``indices`` (ascending), carrying
        ``state`` (routine, open statement and its first line) from call to call."""
        st = state if state is not None else {"current": None, "buf": "", "start": 0}
        self._state = st
        header = state is None and bool(lines) and lines[0].strip() == "%%%"   # S4C-style
        for i in indices:
            raw = lines[i]
            if header:
                header = i == 0 or raw.strip() != "%%%"
                continue
            code = _code(raw).strip()
            if not code:
                continue
            if not st["buf"]:
                h = _HEADER.match(code)
                if h and ";" not in code:
                    word = h.group(1).upper()
                    if word == "MODULE":
                        self.name = h.group(2)
                    elif word in ("PROC", "FUNC", "TRAP"):
                        st["current"] = h.group(2).upper()
                        self.procs[st["current"]] = []
                        self.order.append(st["current"])
                    elif word in ("ENDPROC", "ENDFUNC", "ENDTRAP"):
                        st["current"] = None
                    continue
                if _CONTROL.match(code) and not code.rstrip().endswith(";"):
                    if st["current"] is not None:
                        self.procs[st["current"]].append((i + 1, code))
                    continue
                st["start"] = i + 1
            buf = st["buf"] + " " + code
            while ";" in buf:
                stmt, buf = buf.split(";", 1)
                stmt = stmt.strip()
                if stmt:
                    self._statement(stmt, st["start"], st["current"])
                st["start"] = i + 1
            st["buf"] = buf.strip()

    def _finish(self) -> None:
        st = self._state
        if not self.name:
            raise InputError("not a RAPID module: 'MODULE name' missing", file=self.path, line=1)
        if st["buf"]:
            raise InputError(f"statement not closed with ';': {st['buf'][:30]!r}",
                             file=self.path, line=st["start"])

    def _statement(self, stmt: str, line: int, current: str | None) -> None:
        d = _DATA.match(stmt)
        if d:
            self.data[d.group(3).upper()] = (d.group(2).lower(), (d.group(5) or "").strip(), line)
            return
        if current is None:
            raise InputError(f"statement outside a routine: {stmt[:30]!r}", file=self.path,
                             line=line)
        self.procs[current].append((line, stmt))


def _target(mod: _Module, arg: str, line: int) -> tuple[float, ...]:
    arg = _OPTIONAL_ARG.sub("", arg).strip()
    lit = _SPACES.sub("", arg)
    if lit.startswith("["):
        m = _JT.match(lit)
        if not m:
            raise InputError(f"jointtarget [[j1..j6],[e1..e6]] expected, got {arg[:40]!r}",
                             file=mod.path, line=line)
        return tuple(float(v) for v in m.group(1).split(","))
    decl = mod.data.get(arg.upper())
    if decl is None:
        raise InputError(f"MoveAbsJ target {arg!r} is not a jointtarget declared in module "
                         f"{mod.name}", file=mod.path, line=line)
    typ, value, dline = decl
    if typ == "robtarget":
        raise InputError(f"{arg} is a robtarget: MoveAbsJ takes a jointtarget",
                         file=mod.path, line=dline)
    if typ != "jointtarget":
        raise InputError(f"{arg} is a {typ}, not a jointtarget", file=mod.path, line=dline)
    m = _JT.match(_SPACES.sub("", value))
    if not m:
        raise InputError(f"jointtarget value [[j1..j6],[e1..e6]] expected for {arg}",
                         file=mod.path, line=dline)
    return tuple(float(v) for v in m.group(1).split(","))


_N = NUMBER
_I = r"[-+]?\d{1,6}"
_POSE_RX = rf"\[\[({_N}),({_N}),({_N})\],\[({_N}),({_N}),({_N}),({_N})\]\]"
_ROBTARGET = re.compile(rf"^\[\[({_N}),({_N}),({_N})\],\[({_N}),({_N}),({_N}),({_N})\],"
                        rf"\[({_I}),({_I}),({_I}),({_I})\],\[[^\[\]]*\]\]$")
#: a robtarget declaration and a MoveL / MoveJ exactly as the writer lays them out (the fast
#: path; any other line is read by the line parser)
_RT_PLAIN = re.compile(rf"^[ \t]*LOCAL CONST robtarget ([A-Za-z]\w*):=\[\[({_N}),({_N}),({_N})\],"
                       rf"\[({_N}),({_N}),({_N}),({_N})\],\[({_I}),({_I}),({_I}),({_I})\],"
                       r"\[9E\+09,9E\+09,9E\+09,9E\+09,9E\+09,9E\+09\]\];[ \t]*$", re.M)
_MOVE_PLAIN = re.compile(r"^[ \t]*(MoveL|MoveJ) ([A-Za-z]\w*), ([A-Za-z]\w*), ([A-Za-z]\w*), "
                         r"([A-Za-z]\w*)\\WObj:=([A-Za-z]\w*);[ \t]*$", re.M)
_TOOLDATA = re.compile(rf"^\[(TRUE|FALSE),{_POSE_RX},\[.*\]\]$", re.I)
_WOBJDATA = re.compile(rf'^\[(TRUE|FALSE),(TRUE|FALSE),"[^"]*",{_POSE_RX},{_POSE_RX}\]$', re.I)
_LIST_HEAD = re.compile(rf"^\[\s*({_N})\s*[,\]]")
_ZONE_HEAD = re.compile(r"^\[\s*(TRUE|FALSE)\s*,", re.I)
_T_ARG = re.compile(r"\\T\s*:=", re.I)
_CONC = re.compile(r"^\s*\\Conc\s*,?", re.I)
_ASSIGN = re.compile(r"^([A-Za-z]\w*)\s*:=\s*(.+)$", re.S)
_PART_ASSIGN = re.compile(r"^([A-Za-z]\w*)\s*(?:\.\s*\w+|\{[^}]*\})+\s*:=", re.S)
#: data types whose value the reader uses: an assignment to one of them is followed
_FOLLOWED = ("speeddata", "zonedata", "tooldata", "wobjdata", "robtarget", "jointtarget")
#: largest TCP speed read (mm/s)
MAX_SPEED_READ = 1.0e5
#: cf1 / cf4 / cf6 read (quarter turns; axis 6 of some arms turns many times) and cfx
MAX_QUADRANT = 1000


_NUMBER_RX = re.compile(NUMBER)


def _num(text: str, what: str, limit: float, where: tuple[Path, int]) -> float:
    v = float(text) if _NUMBER_RX.fullmatch(text) else np.nan
    if not abs(v) <= limit:
        raise InputError(f"{what} must be a finite number within +-{limit:g}, got "
                         f"{text[:20]!r}", file=where[0], line=where[1])
    return v


def _quaternion_poses(v: np.ndarray) -> np.ndarray:
    """(k, 4, 4) poses of rows ``x, y, z, q1, q2, q3, q4`` (k, 7) (quaternion scalar first,
    normalized here; the line reader and the fast path alike, so both give the same bits)."""
    v = np.asarray(v, dtype=np.float64).reshape(-1, 7)
    w, a, b, c = v[:, 3], v[:, 4], v[:, 5], v[:, 6]
    norm = np.sqrt(w * w + a * a + b * b + c * c)
    w, a, b, c = w / norm, a / norm, b / norm, c / norm   # scalar form of quaternion_to_rotation
    T = np.zeros((len(v), 4, 4))
    T[:, 0, 0], T[:, 0, 1], T[:, 0, 2] = 1 - 2 * (b * b + c * c), 2 * (a * b - w * c), \
        2 * (a * c + w * b)
    T[:, 1, 0], T[:, 1, 1], T[:, 1, 2] = 2 * (a * b + w * c), 1 - 2 * (a * a + c * c), \
        2 * (b * c - w * a)
    T[:, 2, 0], T[:, 2, 1], T[:, 2, 2] = 2 * (a * c - w * b), 2 * (b * c + w * a), \
        1 - 2 * (a * a + b * b)
    T[:, :3, 3] = v[:, :3]
    T[:, 3, 3] = 1.0
    return T


def _pose_of(groups: tuple[str, ...], what: str, where: tuple[Path, int]) -> np.ndarray:
    """(4, 4) pose of the 7 numbers of ``[[x,y,z],[q1,q2,q3,q4]]`` (quaternion scalar first,
    unit within :data:`QUAT_NORM_TOL`)."""
    x, y, z = (_num(g, f"{what} position", MAX_MM, where) for g in groups[:3])
    w, a, b, c = (_num(g, f"{what} quaternion", 2.0, where) for g in groups[3:7])
    norm = math.sqrt(w * w + a * a + b * b + c * c)
    if not abs(norm - 1.0) <= QUAT_NORM_TOL:
        raise InputError(f"{what} orientation [{', '.join(groups[3:7])}] is not a unit "
                         f"quaternion (norm {norm:.6g}; RAPID needs q1^2 + q2^2 + q3^2 + q4^2 = "
                         "1)", file=where[0], line=where[1])
    return _quaternion_poses([x, y, z, w, a, b, c])[0]


class _Data:
    """Data of the modules read, by name: module-level declarations and what routines assign
    (``rdkSpeed := [...]``) as the program runs."""

    def __init__(self, modules: dict) -> None:
        self.modules = modules
        self.assigned: dict[str, tuple[str, str, Path, int]] = {}

    def get(self, mod: _Module, name: str) -> tuple[str, str, Path, int] | None:
        """(type, value, file, line) of ``name`` (the routine's assignment, the module's, any
        module's declaration), None if not declared in the modules read."""
        key = name.upper()
        if key in self.assigned:
            return self.assigned[key]
        for m in [mod] + [m for m in self.modules.values() if m is not mod]:
            if key in m.data:
                typ, value, line = m.data[key]
                return typ, value, m.path, line
        return None

    def assign(self, mod: _Module, stmt: str, line: int) -> str | None:
        """Follow ``name := value``; the name assigned (None if ``stmt`` is no assignment).
        An assignment to a component (``wobj.uframe := ...``) of a followed datum is refused:
        the reader does not evaluate it."""
        part = _PART_ASSIGN.match(stmt)
        if part:
            decl = self.get(mod, part.group(1))
            if decl is not None and decl[0] in _FOLLOWED:
                raise InputError(f"assignment to a part of {decl[0]} {part.group(1)}: not "
                                 "supported (assign the whole value)", file=mod.path, line=line)
            return part.group(1)
        a = _ASSIGN.match(stmt)
        if not a:
            return None
        decl = self.get(mod, a.group(1))
        if decl is not None and decl[0] in _FOLLOWED:
            self.assigned[a.group(1).upper()] = (decl[0], a.group(2).strip(), mod.path, line)
        return a.group(1)


def _robtarget(data: _Data, mod: _Module, arg: str, line: int
               ) -> tuple[np.ndarray, int, np.ndarray]:
    """(pose (4, 4), branch, joint windows (6, 2)) of a robtarget argument (name or literal)."""
    arg = _OPTIONAL_ARG.sub("", arg).strip()
    where: tuple[Path, int] = (mod.path, line)
    lit = _SPACES.sub("", arg)
    if not lit.startswith("["):
        if "(" in lit:
            raise InputError(f"target {arg[:40]!r} is a function (Offs, RelTool ...): not "
                             "supported; declared or literal robtargets are read", file=mod.path,
                             line=line)
        decl = data.get(mod, arg)
        if decl is None or decl[0] != "robtarget":
            raise InputError(f"{arg!r} is not a robtarget declared in the modules read"
                             + (f" (it is a {decl[0]})" if decl else ""), file=mod.path,
                             line=line)
        lit, where = _SPACES.sub("", decl[1]), (decl[2], decl[3])
    m = _ROBTARGET.match(lit)
    if not m:
        raise InputError(f"robtarget [[x,y,z],[q1,q2,q3,q4],[cf1,cf4,cf6,cfx],[eax]] expected, "
                         f"got {lit[:40]!r}", file=where[0], line=where[1])
    g = m.groups()
    pose = _pose_of(g[:7], "robtarget", where)
    cf = [int(v) for v in g[7:11]]
    if max(map(abs, cf[:3])) > MAX_QUADRANT or not 0 <= cf[3] <= 7:
        raise InputError(f"confdata [{', '.join(g[7:11])}]: cf1, cf4, cf6 must be quadrant "
                         f"numbers within +-{MAX_QUADRANT} and cfx 0..7", file=where[0],
                         line=where[1])
    return pose, _CFX_BRANCH[cf[3]], _quadrant_window(cf[0], cf[1], cf[2])


#: branch of every cfx 0..7
_CFX_BRANCH_ARRAY = branch_of_abb_cfx(np.arange(8))
_CFX_BRANCH = _CFX_BRANCH_ARRAY.tolist()


@functools.lru_cache(maxsize=4096)
def _quadrant_window(cf1: int, cf4: int, cf6: int) -> np.ndarray:
    """Joint windows (6, 2) of ``cf1, cf4, cf6`` (cached: a program holds few; read-only)."""
    win = abb_quadrant_windows([[cf1, cf4, cf6]])[0]
    win.flags.writeable = False
    return win


def _speed_of(data: _Data, mod: _Module, arg: str, line: int, rec: PointRecorder) -> float:
    """v_tcp (mm/s) of a speed argument: ``\\V:=`` (overrides), a declared or literal
    speeddata, a predefined ``v<N>`` (:data:`SPEEDS`); NaN for ``\\T:=`` (time), ``vmax`` and
    names neither declared in the modules read nor predefined (the controller's own data, or a
    typo the controller refuses: said in a warning once per name)."""
    where = (mod.path, line)
    v = _V_ARG.search(arg)
    if v:
        value = _num(v.group(1), "\\V speed (mm/s)", MAX_SPEED_READ, where)
    elif _T_ARG.search(arg):
        return np.nan
    else:
        name = _OPTIONAL_ARG.sub("", arg).strip()
        decl = None if name.startswith("[") else data.get(mod, name)
        text = decl[1] if decl is not None and decl[0] == "speeddata" else (
            name if name.startswith("[") else None)
        if text is not None:
            m = _LIST_HEAD.match(text.strip())
            if not m:
                raise InputError(f"speeddata [v_tcp, v_ori, v_leax, v_reax] expected, got "
                                 f"{text[:30]!r}", file=decl[2] if decl else mod.path,
                                 line=decl[3] if decl else line)
            value = _num(m.group(1), "speeddata v_tcp (mm/s)", MAX_SPEED_READ, where)
        else:
            m = _SPEED_NAME.fullmatch(name)
            if m and int(m.group(1)) in SPEEDS:
                return float(m.group(1))
            if name.lower() != "vmax" and ("speed", name) not in rec.meta:
                rec.meta[("speed", name)] = True
                rec.warnings.append(f"{mod.path}:{line}: speeddata {name} is neither declared "
                                    "in the modules read nor predefined: its speed is not read")
            return np.nan
    if not value > 0:
        raise InputError(f"TCP speed must be positive, got {value:g} mm/s", file=mod.path,
                         line=line)
    return value


def _fine(data: _Data, mod: _Module, arg: str) -> bool:
    """A stop point: ``fine``, ``\\Inpos``, a zonedata whose finep is TRUE."""
    if re.search(r"\\Inpos", arg, re.I):
        return True
    name = arg.split("\\")[0].strip()
    if name.lower() == "fine":
        return True
    decl = data.get(mod, name) if not name.startswith("[") else ("zonedata", name, None, 0)
    if decl is not None and decl[0] == "zonedata":
        m = _ZONE_HEAD.match(decl[1].strip())
        return bool(m) and m.group(1).upper() == "TRUE"
    return False


def _frames(data: _Data, mod: _Module, tool: str, wobj: str, line: int, rec: PointRecorder
            ) -> tuple[np.ndarray | None, np.ndarray | None]:
    """(flange_T_tcp, base_T_user) of a move's tool and work object: tool0 / wobj0 identity,
    a declared tooldata tframe / wobjdata uframe * oframe, None if not declared in the modules
    read (the controller's, said in a warning once)."""
    out = []
    for name, typ, builtin in ((tool, "tooldata", "tool0"), (wobj or "wobj0", "wobjdata",
                                                             "wobj0")):
        if name.lower() == builtin:
            out.append(np.eye(4))
            continue
        decl = data.get(mod, name)
        if decl is None or decl[0] != typ:
            if ("frame", name) not in rec.meta:
                rec.meta[("frame", name)] = True
                rec.warnings.append(f"{mod.path}:{line}: {typ} {name} is not declared in the "
                                    "modules read: its frame is the controller's")
            out.append(None)
            continue
        where = (decl[2], decl[3])
        lit = _SPACES.sub("", decl[1])
        rx = _TOOLDATA if typ == "tooldata" else _WOBJDATA
        m = rx.match(lit)
        if not m:
            raise InputError(f"{typ} {name}: " + ("[robhold,[[x,y,z],[q1..q4]],[loaddata]]"
                             if typ == "tooldata" else
                             '[robhold,ufprog,"ufmec",[[uframe]],[[oframe]]]') + " expected",
                             file=where[0], line=where[1])
        if typ == "tooldata":
            if m.group(1).upper() != "TRUE":
                raise InputError(f"tooldata {name} is a stationary tool (robhold FALSE): not "
                                 "supported", file=where[0], line=where[1])
            out.append(_pose_of(m.groups()[1:8], f"tooldata {name} tframe", where))
        else:
            if m.group(1).upper() != "FALSE" or m.group(2).upper() != "TRUE":
                raise InputError(f"wobjdata {name} is held by the robot or moved by a "
                                 "mechanical unit (robhold TRUE / ufprog FALSE): not supported",
                                 file=where[0], line=where[1])
            g = m.groups()
            out.append(_pose_of(g[2:9], f"wobjdata {name} uframe", where)
                       @ _pose_of(g[9:16], f"wobjdata {name} oframe", where))
    return out[0], out[1]


def _same_frames(a: tuple, b: tuple) -> bool:
    """Two (flange_T_tcp, base_T_user) pairs are the same (None: the controller's)."""
    return all((x is None and y is None) or (x is not None and y is not None
                                             and np.array_equal(x, y)) for x, y in zip(a, b))


def _move_args(stmt: str, word: str, mod: _Module, line: int) -> tuple[list[str], str, str]:
    """(positional arguments, tool name, work object name) of a Move instruction."""
    rest = _CONC.sub("", stmt[len(word):])
    args = [a for a in _split_args(rest) if a]
    if args and args[0].startswith("\\"):
        args = args[1:]
    if len(args) < 4:
        raise InputError(f"{word} target, speed, zone, tool expected", file=mod.path, line=line)
    wobj = re.search(r"\\WObj\s*:=\s*(\w+)", ",".join(args[3:]), re.I)
    return args, args[3].split("\\")[0].strip(), wobj.group(1) if wobj else ""


_PROC_AT = re.compile(r"\s*(?:LOCAL\s+)?PROC\s+(\w+)", re.I)


def _proc_names(text: str) -> list[str]:
    """Names of the routines ``PROC name`` (optionally ``LOCAL``) that start a line of
    ``text``, in order: the lines holding the word are found by a plain search first (an ASCII
    text's lower case keeps its positions), and only those are matched."""
    if not text.isascii():
        return [m.group(1) for m in re.finditer(r"^" + _PROC_AT.pattern, text, re.I | re.M)]
    low, names, end = text.lower(), [], 0
    pos = low.find("proc")
    while pos >= 0:
        start = text.rfind("\n", 0, pos) + 1
        m = _PROC_AT.match(text, start) if start >= end else None  # matches do not overlap
        if m:
            names.append(m.group(1))
            end = m.end()
        pos = low.find("proc", pos + 1)
    return names


def read(path: str | os.PathLike) -> ReadProgram:
    """Read a RAPID module: the moves of its entry routine, following calls.

    The entry routine is ``main`` if the module has one, else ``<module>_path``, else the first
    routine. Calls of routines of the same module or of a module beside it (``*.mod``) are
    followed. MoveAbsJ (jointtargets) and MoveL / MoveJ (robtargets, declared or literal) are
    read; speeddata, zonedata, tooldata and wobjdata come from the declarations of the modules
    read (and what the routines assign to them), ``tool0`` / ``wobj0`` are the identity.
    MoveC, Trigg*, Search* ... raise InputError.

    Parameters
    ----------
    path
        The .mod file.

    Returns
    -------
    ReadProgram
        ``joints_deg`` (n, 6) in degrees (NaN rows at robtargets); ``speed`` v_tcp in mm/s;
        ``user_T_tcp`` the robtargets in the work object, ``branch`` from cfx,
        ``joint_window_deg`` from cf1, cf4, cf6; ``tool_name`` / ``wobj_name`` of the first
        move, ``flange_T_tcp`` / ``base_T_user`` the tframe and uframe * oframe of the first
        Cartesian move.
    """
    main = Path(path)
    rec = PointRecorder()
    first = _Module(main)
    modules = {main.resolve(): first}
    data = _Data(modules)
    index: dict[str, Path] | None = None

    def find_proc(proc: str) -> tuple[_Module, str] | None:
        nonlocal index
        for mod in modules.values():
            if proc in mod.procs:
                return mod, proc
        if index is None:
            index = {}
            for cand in sorted(main.parent.iterdir()):
                if cand.suffix.lower() == ".mod" and cand.resolve() not in modules:
                    for name in _proc_names("\n".join(read_text(cand))):
                        index.setdefault(name.upper(), cand)
        cand = index.get(proc)
        if cand is None:
            return None
        mod = modules.setdefault(cand.resolve(), _Module(cand))
        return mod, proc

    def cartesian_move(mod: _Module, word: str, stmt: str, line: int, fidx: int) -> None:
        args, tool, wobj = _move_args(stmt, word, mod, line)
        pose, branch, window = _robtarget(data, mod, args[0], line)
        names = (tool.upper(), (wobj or "wobj0").upper())
        firsts = rec.meta.setdefault("cart_frames", names + (mod.path, line))
        if names != firsts[:2]:
            raise InputError(f"the tool or work object changes between Cartesian moves "
                             f"({firsts[0]}\\WObj:={firsts[1]} at {firsts[2].name}:{firsts[3]}): "
                             "one tool and work object per program is supported (not yet a "
                             "change between motion points)", file=mod.path, line=line)
        if "frames_T" not in rec.meta:
            rec.meta["frames_T"] = _frames(data, mod, tool, wobj, line, rec)
        rec.meta.setdefault("tool", (tool, wobj))
        rec.add(None, _speed_of(data, mod, args[1], line, rec), "mm/s", _fine(data, mod, args[2]),
                "MoveL" if word.upper() == "MOVEL" else "MoveJ", fidx, line, pose=pose,
                branch=branch, window=window)

    def fast_moves(mod: _Module, a: int, b: int, fidx: int) -> bool:
        """Plain moves a..b-1 of ``mod`` at once; False (nothing done) where one needs the
        line reader: a target that is not a plain robtarget of the module or is assigned, a
        value out of range, tools or work objects that change, a speed that warns or fails."""
        mv = mod.moves
        rows = mv.rows[a:b]
        if (rows < 0).any():
            return False
        if data.assigned and not data.assigned.keys().isdisjoint(mod.data.names[rows].tolist()):
            return False
        r0 = int(rows[0]) if len(rows) else 0
        if (rows == np.arange(r0, r0 + len(rows))).all():   # the writer's order: views, no copy
            v, cf = mod.data.values[r0:r0 + len(rows)], mod.data.cf[r0:r0 + len(rows)]
        else:
            v, cf = mod.data.values[rows], mod.data.cf[rows]
        w, x, y, z = v[:, 3], v[:, 4], v[:, 5], v[:, 6]
        norm = np.sqrt(w * w + x * x + y * y + z * z)
        if not ((np.abs(v[:, :3]) <= MAX_MM).all() and (np.abs(v[:, 3:]) <= 2.0).all()
                and (np.abs(norm - 1.0) <= QUAT_NORM_TOL).all()
                and (np.abs(cf[:, :3]) <= MAX_QUADRANT).all()
                and ((cf[:, 3] >= 0) & (cf[:, 3] <= 7)).all()):
            return False
        if not (mv.tool.same(a, b) and mv.wobj.same(a, b)):
            return False
        tool, wobj = mv.tool.distinct(a, a + 1)[0], mv.wobj.distinct(a, a + 1)[0]
        names_tw = (tool.upper(), wobj.upper())
        if "cart_frames" in rec.meta and names_tw != rec.meta["cart_frames"][:2]:
            return False
        lines_1 = mv.index[a:b] + 1
        quiet = PointRecorder()             # speeds and zones of the names, without side effects
        try:
            speed_of = {k: _speed_of(data, mod, k, int(lines_1[0]), quiet)
                        for k in mv.speed.distinct(a, b)}
        except InputError:
            return False
        if quiet.warnings:
            return False
        fine_of = {k: _fine(data, mod, k) for k in mv.zone.distinct(a, b)}
        # what the line reader does at the first Cartesian move, then all points at once
        rec.meta.setdefault("cart_frames", names_tw + (mod.path, int(lines_1[0])))
        if "frames_T" not in rec.meta:
            rec.meta["frames_T"] = _frames(data, mod, tool, wobj, int(lines_1[0]), rec)
        rec.meta.setdefault("tool", (tool, wobj))
        k = b - a
        # the poses and windows kept as read (7 numbers, 3 quadrants a point), made by rows
        rec.add_many(None, mv.speed.mapped(a, b, speed_of, np.float64),
                     np.full(k, "mm/s"), mv.zone.mapped(a, b, fine_of, bool),
                     choose(mv.movel[a:b], "MoveL", "MoveJ"),
                     fidx, lines_1, poses=RowArray(_quaternion_poses, [v], (4, 4)),
                     branch=_CFX_BRANCH_ARRAY[cf[:, 3]],
                     window=RowArray(abb_quadrant_windows, [cf[:, :3].astype(np.int16)], (6, 2)))
        return True

    def statement(mod: _Module, line: int, stmt: str, stack: list[str], proc: str,
                  fidx: int) -> None:
        word = stmt.split(None, 1)[0].split("\\")[0]
        if word.upper() == "MOVEABSJ":
            args, tool, wobj = _move_args(stmt, word, mod, line)
            joints = _target(mod, args[0], line)
            rec.meta.setdefault("tool", (tool, wobj))
            rec.add(joints, _speed_of(data, mod, args[1], line, rec), "mm/s",
                    _fine(data, mod, args[2]), "MoveAbsJ", fidx, line)
        elif word.upper() in ("MOVEL", "MOVEJ"):
            cartesian_move(mod, word, stmt, line, fidx)
        elif _CART_MOVES.match(word):
            raise InputError(f"{word} is not supported (ofpcomp reads MoveAbsJ, MoveL and "
                             "MoveJ)", file=mod.path, line=line)
        elif _CONTROL.match(word):
            if "control" not in rec.meta:
                rec.meta["control"] = True
                rec.warnings.append(f"{mod.path}:{line}: control flow is not interpreted; "
                                    "motions are read in file order")
        elif (assigned := data.assign(mod, stmt, line)) is not None:
            frames = rec.meta.get("cart_frames")
            if frames and assigned.upper() in frames[:2] and not _same_frames(
                    _frames(data, mod, *frames[:2], line, rec), rec.meta["frames_T"]):
                raise InputError(f"{assigned} changes after the first Cartesian move "
                                 f"({frames[2].name}:{frames[3]}): one tool and work object "
                                 "per program is supported", file=mod.path, line=line)
        elif re.fullmatch(r"[A-Za-z]\w*", stmt.strip()):
            found = find_proc(stmt.strip().upper())
            if found is not None:  # else an instruction without arguments (Stop, ...)
                run(found[0], found[1], stack + [proc])

    def run(mod: _Module, proc: str, stack: list[str]) -> None:
        if proc in stack:
            raise InputError(f"routine call cycle: {' -> '.join(stack + [proc])}", file=mod.path)
        fidx = rec.file_index(mod.path)
        for line, stmt in mod.procs[proc]:
            if line is not None:
                statement(mod, line, stmt, stack, proc, fidx)
            elif not fast_moves(mod, *stmt, fidx):
                for k in range(*stmt):
                    statement(mod, *mod.moves.statement(k), stack, proc, fidx)

    entry = next((p for p in ("MAIN", f"{first.name.upper()}{ROUTINE_SUFFIX.upper()}")
                  if p in first.procs), first.order[0] if first.order else None)
    if entry is None:
        raise InputError("the module has no routine to run", file=main)
    run(first, entry, [])
    tool, wobj = rec.meta.get("tool", ("", ""))
    flange_T_tcp, base_T_user = rec.meta.get("frames_T", (None, None))
    return rec.build(KEY, first.name, main, tool_name=tool, wobj_name=wobj,
                     flange_T_tcp=flange_T_tcp, base_T_user=base_T_user)
