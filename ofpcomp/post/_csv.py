"""Program CSV (docs/architecture.md): ``j1..j6`` controller joints in degrees, one row per
path point, optionally followed by the target ``x,y,z`` (mm), ``w,p,r`` (deg).

Named ``program_csv`` so it never shadows the standard library's :mod:`csv`; its registry key is
``csv``. CSV files are not stored on a controller, so joints get 6 decimals by default (1e-6 deg,
about 4e-5 mm at 2.5 m). The file has no program name inside: a path with a ``.csv`` suffix is
written exactly there.
"""

from __future__ import annotations

import os
import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ofpcomp.base import InputError, chunks, write_files
from ofpcomp.post._program import PointRecorder, ProgramSpec, ReadProgram, WrittenProgram
from ofpcomp.post._common import (NUMBER, fixed_strings, fixed_values,
    output_location, read_bytes, render_records, sanitize_name, text_lines, writer_settings)

KEY = "csv"
SUFFIXES = (".csv", ".CSV")
DESCRIPTION = "program CSV: j1..j6 (controller joints, deg)[, x,y,z,w,p,r target]"
DEFAULT_DECIMALS = 6
DEFAULT_MAX_LINES = None
JOINT_COLUMNS = ("j1", "j2", "j3", "j4", "j5", "j6")
TARGET_COLUMNS = ("x", "y", "z", "w", "p", "r")
_NUM = re.compile(NUMBER)


def main_file(path, name: str = "") -> tuple[Path, str, str, str, list[str]]:
    """``(folder, file stem, suffix, program name, notes)``: a named file keeps its name exactly
    (the program name is the stem: a CSV is not loaded by a controller); a folder gets
    ``sanitize_name(name)``."""
    folder, stem, suffix = output_location(path, SUFFIXES)
    if stem:
        return folder, stem, suffix, stem, []
    name = sanitize_name(name, KEY)
    return folder, name, suffix, name, []


def write(joints_deg: np.ndarray, spec: ProgramSpec, path: str | os.PathLike) -> WrittenProgram:
    """Write a program CSV.

    Parameters
    ----------
    joints_deg
        (n, 6) float, controller joints in degrees.
    spec
        Uses ``decimals``, ``targets_xyzwpr`` (written with the same decimals) and ``name``
        (file name when ``path`` is a folder).
    path
        The .csv file or a folder.

    Returns
    -------
    WrittenProgram
    """
    q, decimals, _ = writer_settings(joints_deg, spec, controller="CSV",
                                     default_decimals=DEFAULT_DECIMALS)
    n = len(q)
    folder, stem, suffix, name, _ = main_file(path, spec.name)
    columns = list(JOINT_COLUMNS)
    targets = None
    if spec.targets_xyzwpr is not None:
        targets = np.asarray(spec.targets_xyzwpr, dtype=np.float64)
        columns += TARGET_COLUMNS
    row = ",".join(["%s"] * len(columns)) + "\n"

    def text():
        """The file's text in pieces: the header, then the rows chunk by chunk (a long path's
        strings are never all held)."""
        yield ",".join(columns) + "\n"
        for sl in chunks(n):
            values = fixed_strings(q[sl], decimals)  # flat, row-major: 6 per point
            cells = [values[j::6] for j in range(6)]
            if targets is not None:
                t = fixed_strings(targets[sl], decimals)
                cells += [t[j::6] for j in range(6)]
            yield render_records(row, cells)

    target = folder / f"{stem}{suffix}"
    paths = write_files({target: text()}, encoding="ascii")
    written = fixed_values(q, decimals)
    return WrittenProgram(
        fmt=KEY, name=name, paths=paths, programs=[name], joints_deg=written,
        joints_float32_deg=written.astype(np.float32).astype(np.float64),
        line_counts=[n + 1], points_per_program=[n], decimals=decimals, warnings=[])


#: what the number cells of a file may be made of; with only these characters ``float`` accepts
#: exactly the strings :data:`~ofpcomp.post._common.NUMBER` matches (no inf, nan or ``_``)
_NUMBER_TEXT = re.compile(r"[0-9eE+\-.,\s]*")


#: the characters of rows numpy's text reader parses here (deleted: nothing may be left)
_PLAIN = str.maketrans("", "", "0123456789.+-eE,")


def _plain_cells(part: list[str], text: str, ncols: int) -> np.ndarray | None:
    """(k, ncols) values of rows ``part`` (k,) (joined: ``text``) of plain numbers and commas
    (this writer's layout: no blanks), by numpy's text reader, or None (then ``float`` of each
    cell decides). numpy converts a cell with PyOS_string_to_double, the conversion ``float``
    makes (it strips blanks first; there are none): the same doubles, about twice as fast."""
    if text.translate(_PLAIN):
        return None
    try:
        cells = np.loadtxt(part, delimiter=",", comments=None, dtype=np.float64, ndmin=2)
    except ValueError:
        return None
    return cells if cells.shape == (len(part), ncols) else None


def _fast_rows(rows: Sequence[str], ncols: int, cols_j: list[int],
               cols_t: list[int] | None) -> tuple[np.ndarray, np.ndarray | None] | None:
    """All data rows at once: (n, 6) joints and (n, 6) targets (None without targets), or None
    if any row needs the row-by-row reader (blank or ``#`` lines, ignored columns, a cell that
    is not a number, a wrong cell count, joints that are not finite: it explains the problem).
    """
    used = cols_j + (cols_t or [])
    if not rows or len(used) != ncols:
        return None
    joints = np.empty((len(rows), 6))
    targets = np.empty((len(rows), 6)) if cols_t else None
    for sl in chunks(len(rows)):  # a long file's strings are made one chunk at a time
        part = list(rows[sl])
        if not _NUMBER_TEXT.fullmatch(text := ",".join(part)):
            return None
        if list(map(str.count, part, [","] * len(part))).count(ncols - 1) != len(part) or \
                not all(map(str.strip, part)):
            return None
        cells = _plain_cells(part, text, ncols)
        if cells is None:
            try:
                cells = np.array(list(map(float, text.split(",")))).reshape(len(part), ncols)
            except ValueError:
                return None
        joints[sl] = cells[:, cols_j]   # the columns taken chunk by chunk: no (n, ncols) table
        if cols_t:
            targets[sl] = cells[:, cols_t]
    if not np.isfinite(joints).all():
        return None
    return joints, targets


def read(path: str | os.PathLike) -> ReadProgram:
    """Read a program CSV (``#`` lines and blank lines are skipped; columns in any order).

    Parameters
    ----------
    path
        The .csv file.

    Returns
    -------
    ReadProgram
        ``joints_deg`` (n, 6); ``targets_xyzwpr`` (n, 6) if all six target columns are there.
    """
    p = Path(path)
    lines = text_lines(read_bytes(p))   # a plain file's lines kept as its bytes (no str a line)
    rec = PointRecorder()
    fidx = rec.file_index(p)
    header: list[str] | None = None
    targets: list[tuple[float, ...]] | np.ndarray = []
    cols_j = cols_t = None
    for i, ln in enumerate(lines):
        s = ln.strip()
        if not s or s.startswith("#"):
            continue
        cells = [c.strip() for c in s.split(",")]
        if header is None:
            header = [c.lower() for c in cells]
            if all(f"q{k}" in header for k in range(1, 7)) and "j1" not in header:
                raise InputError("columns q1..q6 are model joints; a program CSV holds "
                                 "controller joints j1..j6", file=p, line=i + 1)
            missing = [c for c in JOINT_COLUMNS if c not in header]
            if missing:
                raise InputError(f"header must name the columns j1..j6 (missing "
                                 f"{', '.join(missing)})", file=p, line=i + 1)
            if len(set(header)) != len(header):
                raise InputError("a column name appears twice in the header", file=p, line=i + 1)
            cols_j = [header.index(c) for c in JOINT_COLUMNS]
            if all(c in header for c in TARGET_COLUMNS):
                cols_t = [header.index(c) for c in TARGET_COLUMNS]
            unknown = [c for c in header if c not in JOINT_COLUMNS + TARGET_COLUMNS]
            if unknown:
                rec.warnings.append(f"{p}:{i + 1}: columns ignored: {', '.join(unknown)}")
            fast = _fast_rows(lines[i + 1:], len(header), cols_j, cols_t)
            if fast is not None:
                joints, t = fast
                rec.add_many(joints, np.full(len(joints), np.nan), np.full(len(joints), ""),
                             np.zeros(len(joints), dtype=bool), np.full(len(joints), ""), fidx,
                             np.arange(i + 2, i + 2 + len(joints)))
                if cols_t:
                    targets = t
                break
            continue
        if len(cells) != len(header):
            raise InputError(f"{len(header)} values expected, got {len(cells)}", file=p,
                             line=i + 1)
        for c in cols_j + (cols_t or []):
            if not _NUM.fullmatch(cells[c]):
                raise InputError(f"column {header[c]}: a number expected, got {cells[c]!r}",
                                 file=p, line=i + 1)
        joints = tuple(float(cells[c]) for c in cols_j)
        if not np.isfinite(joints).all():
            raise InputError("joint values must be finite", file=p, line=i + 1)
        rec.add(joints, np.nan, "", False, "", fidx, i + 1)
        if cols_t:
            targets.append(tuple(float(cells[c]) for c in cols_t))
    if header is None:
        raise InputError("empty file: a header j1..j6 expected", file=p, line=1)
    return rec.build(KEY, p.stem, p, targets_xyzwpr=np.asarray(targets, float).reshape(-1, 6)
                     if cols_t else None)
