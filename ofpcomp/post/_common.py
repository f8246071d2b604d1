"""Helpers every post-processor shares: sanitising CAM text, number formatting, atomic writes.

Sanitising
----------
Free text from CAM (PARTNO, PPRINT, file names) must never break the syntax of a robot program or
smuggle an instruction into it. :func:`sanitize_name` and :func:`sanitize_comment` work on a
*whitelist*: whatever comes in (any unicode), what comes out matches a strict regular expression
(:data:`NAME_PATTERNS`, :data:`COMMENT_PATTERN`). Non-ASCII letters are transliterated where
Unicode gives a decomposition (``é`` -> ``e``) and dropped otherwise.

Numbers and rounding
--------------------
Joint values are written with a fixed number of decimals. The default is 5 for the controller
formats, chosen so the program read back reaches the targets within 0.001 mm:

* Controllers store positions as 32-bit floats (FANUC and KUKA ``REAL``, ABB ``num``). A float32
  has a 24-bit significand: its spacing is 7.6e-6 deg for 64 <= |J| < 128 deg, 1.5e-5 deg for
  128 <= |J| < 256 and 3.1e-5 deg for 256 <= |J| < 512. A sixth decimal (1e-6 deg) is therefore
  lost on the controller for any |J| >= 16 deg; the fifth survives up to 128 deg and is at the
  float32 grid beyond. Five decimals is the most that is worth writing.
* Rounding to d decimals moves a joint by at most 0.5e-d deg. The lever arms of the M-710iC/50
  (up to 2.49 m from J1, 2.34 m from J2, 1.47 m from J3 with a 250 mm tool) turn 0.5e-5 deg into
  at most ~2.2e-4 mm per joint; the linear worst case with every joint off at once is 4.3e-4 mm.
  Over 200 000 random poses in the whole joint range (FANUC J2/J3 coupling applied) the largest
  TCP error is 0.029 mm for 3 decimals (what the pendant shows), 0.0029 mm for 4 and 3.0e-4 mm
  for 5; adding the controller's own float32 storage, 5.3e-4 mm for 5 decimals and 3.9e-4 mm for
  6 (float32 dominates: a sixth decimal buys nothing). So 5 is the least that meets 0.001 mm and
  the most worth writing. ``tests/test_post_rounding.py`` checks this with the nominal DH table
  (``python tests/test_post_rounding.py`` prints the figures).
* CSV files are not stored on a controller, so they default to 6 decimals.

Writers return the values exactly as a reader of the text gets them, so callers can run them
through the identified model: :func:`fixed_strings` / :func:`format_fixed` give the text,
:func:`fixed_values` the exact float of every string (what ``float(text)`` returns, computed
without parsing) and :func:`parse_fixed` parses any number strings.

Files
-----
:func:`finish_program` writes every file of a program with :func:`ofpcomp.base.write_files` (ASCII):
each to a temporary file in the target folder first, renamed only when all of them are complete,
so a failure leaves nothing half-written.
"""

from __future__ import annotations

import os
import re
import unicodedata
from collections.abc import Sequence
from typing import NamedTuple
from pathlib import Path

import numpy as np

from ofpcomp.base import POLICY, InputError, chunks, write_files
from ofpcomp.post._program import RowArray, WrittenProgram

#: format keys known to the sanitisers (the post-processor registry uses the same keys)
FORMAT_KEYS = ("fanuc-ls", "kuka-krl", "abb-rapid", "csv")

#: longest program / module name per format.
#: FANUC: 36 (fanuc-ls-vscode diagnostics and HandlingTool V9.40 12.2.7, docs/formats.md 1.5);
#: KRL: 24 characters for names (KRL identifier limit); RAPID: identifiers up to 32 characters;
#: CSV: only a file name, kept to a comfortable 64.
NAME_MAX_LEN = {"fanuc-ls": 36, "kuka-krl": 24, "abb-rapid": 32, "csv": 64}

#: what a sanitised name always matches
NAME_PATTERNS = {
    "fanuc-ls": re.compile(r"[A-Z][A-Z0-9_]{0,35}"),
    "kuka-krl": re.compile(r"[A-Za-z][A-Za-z0-9_]{0,23}"),
    "abb-rapid": re.compile(r"[A-Za-z][A-Za-z0-9_]{0,31}"),
    "csv": re.compile(r"[A-Za-z][A-Za-z0-9_]{0,63}"),
}

#: default longest comment per format. FANUC: the program COMMENT attribute holds 16 characters
#: (docs/formats.md 1.2); KRL and RAPID comment lines are kept to 80.
COMMENT_MAX_LEN = {"fanuc-ls": 16, "kuka-krl": 80, "abb-rapid": 80, "csv": 80}

#: characters a comment may keep: letters, digits, space and punctuation that has no meaning in
#: any of the languages (no ; " ' ! & % $ @ [ ] { } < > \ ` ^ | ~ ? : line breaks or tabs).
_COMMENT_KEEP = "A-Za-z0-9 _\\-+.,/()#="
#: what a sanitised comment always matches (it also never starts or ends with a space)
_COMMENT_EDGE = "A-Za-z0-9_\\-+.,/()#="
COMMENT_PATTERN = re.compile(rf"(?:[{_COMMENT_EDGE}](?:[{_COMMENT_KEEP}]*[{_COMMENT_EDGE}])?)?")

#: a name that sanitises to nothing gets this
DEFAULT_NAME = "PROGRAM"

# Words a program or module may not be called (case-insensitive): language keywords where the
# name appears in code, and Windows device names because names become file names.
_WINDOWS_DEVICES = {"CON", "PRN", "AUX", "NUL"} | {f"COM{i}" for i in range(10)} | {
    f"LPT{i}" for i in range(10)}
_RESERVED = {
    "fanuc-ls": _WINDOWS_DEVICES,
    "kuka-krl": _WINDOWS_DEVICES | set(
        "AND ANIN ANOUT AXIS B_AND B_EXOR B_NOT B_OR BOOL BRAKE CASE CCLOSE CHAR CIRC CIRC_REL "
        "CONST CONTINUE COPEN CREAD CWRITE DECL DEF DEFAULT DEFDAT DEFFCT DELAY DO E6AXIS E6POS "
        "ELSE END ENDDAT ENDFCT ENDFOR ENDIF ENDLOOP ENDSPLINE ENDSWITCH ENDWHILE ENUM EXIT EXOR "
        "EXT EXTFCT FALSE FOR FRAME GLOBAL GOTO HALT IF IMPORT INT INTERRUPT IS LIN LIN_REL LOOP "
        "MAXIMUM MINIMUM NOT OFF ON OR POS PRIO PTP PTP_REL PUBLIC REAL REPEAT RESUME RETURN SCIRC "
        "SEC SIGNAL SLIN SPL SPLINE SPTP STEP STRUC SWITCH THEN TO TRIGGER TRUE UNTIL WAIT WHEN "
        "WHILE".split()),
    "abb-rapid": _WINDOWS_DEVICES | set(
        "ALIAS AND BACKWARD CASE CONNECT CONST DEFAULT DIV DO ELSE ELSEIF ENDFOR ENDFUNC ENDIF "
        "ENDMODULE ENDPROC ENDRECORD ENDTEST ENDTRAP ENDWHILE ERROR EXIT FALSE FOR FROM FUNC GOTO "
        "IF INOUT LOCAL MOD MODULE NOSTEPIN NOT NOVIEW OR PERS PROC RAISE READONLY RECORD RETRY "
        "RETURN STEP SYSMODULE TEST THEN TO TRAP TRUE TRYNEXT UNDO VAR VIEWONLY WHILE WITH XOR "
        "MAIN".split()),
    "csv": _WINDOWS_DEVICES,
}

# letters Unicode does not decompose to ASCII but that have a usual transliteration
_TRANSLIT = str.maketrans({
    "ß": "ss", "ẞ": "SS", "æ": "ae", "Æ": "AE", "ø": "o", "Ø": "O", "œ": "oe", "Œ": "OE",
    "đ": "d", "Đ": "D", "ł": "l", "Ł": "L", "þ": "th", "Þ": "TH", "ð": "d", "Ð": "D",
    "ı": "i", "µ": "u",
})


def _check_fmt(fmt: str) -> str:
    if fmt not in FORMAT_KEYS:
        raise InputError(f"unknown program format {fmt!r}; expected one of {', '.join(FORMAT_KEYS)}")
    return fmt


def to_ascii(raw: str) -> str:
    """Transliterate to ASCII: decompose accents (NFKD), map a few letters, drop the rest.

    Parameters
    ----------
    raw
        Any text.

    Returns
    -------
    str
        ASCII text (control characters included; the sanitisers remove those).
    """
    text = unicodedata.normalize("NFKD", str(raw).translate(_TRANSLIT))
    return text.encode("ascii", "ignore").decode("ascii")


def sanitize_name(raw: str, fmt: str, max_len: int | None = None) -> str:
    """A program / module name the controller accepts, made from any text.

    Rules: ASCII letters, digits and ``_`` only (everything else becomes ``_``, runs of ``_`` are
    collapsed and stripped at both ends); starts with a letter (a leading digit gets a ``P``
    prefix, as RoboDK does); at most :data:`NAME_MAX_LEN` characters (or ``max_len``); FANUC names
    are upper case; language keywords and Windows device names get a ``_P`` suffix; a name that
    sanitises to nothing becomes :data:`DEFAULT_NAME`.

    Parameters
    ----------
    raw
        Raw name (file stem, PARTNO text ...), any unicode.
    fmt
        Format key, one of :data:`FORMAT_KEYS`.
    max_len
        Tighter length limit (e.g. 8 for old FANUC controllers), at most the format's limit.

    Returns
    -------
    str
        A name matching ``NAME_PATTERNS[fmt]`` and at most ``max_len`` long.
    """
    _check_fmt(fmt)
    limit = NAME_MAX_LEN[fmt] if max_len is None else min(int(max_len), NAME_MAX_LEN[fmt])
    if limit < 4:
        raise InputError(f"a program name limit of {limit} characters is too short (need >= 4)")
    name = re.sub(r"[^A-Za-z0-9]+", "_", to_ascii(raw)).strip("_")
    if fmt == "fanuc-ls":
        name = name.upper()
    if not name:
        name = DEFAULT_NAME
    if not name[0].isalpha():
        name = "P" + name
    if name.upper() in _RESERVED[fmt]:
        name = name + "_P"
    name = name[:limit].rstrip("_")
    if name.upper() in _RESERVED[fmt]:  # cutting can recreate a reserved word ("END_P" -> "END")
        name = name[: limit - 2] + "_P"
    return name


def fit_name(base: str, suffix: str, max_len: int) -> str:
    """``base + suffix`` cut from the base so the whole is at most ``max_len`` long.

    Parameters
    ----------
    base
        A sanitised name.
    suffix
        What to append (e.g. ``"_001"``), made of name characters.
    max_len
        Length limit of the result.
    """
    keep = max(1, max_len - len(suffix))
    return base[:keep].rstrip("_") + suffix


def sanitize_comment(raw: str, fmt: str, max_len: int | None = None) -> str:
    """A comment that cannot break out of its comment or string in the target language.

    Everything outside a small whitelist (:data:`COMMENT_PATTERN`: letters, digits, space and
    ``_ - + . , / ( ) # =``) is replaced by a space; that removes line breaks, quotes, ``;`` (FANUC
    line end, KRL comment), ``!`` (FANUC remark, RAPID comment), ``\\``, brackets and any
    non-ASCII character that has no transliteration. Whitespace runs collapse to one space, the
    result is stripped and cut to ``max_len`` (default :data:`COMMENT_MAX_LEN`). For KRL a leading
    ``FOLD`` / ``ENDFOLD`` word, which the KUKA editor would take for a fold marker, is prefixed
    with ``_``.

    Parameters
    ----------
    raw
        Raw text (PPRINT, PARTNO ...), any unicode.
    fmt
        Format key, one of :data:`FORMAT_KEYS`.
    max_len
        Length limit; default per format.

    Returns
    -------
    str
        Possibly empty text that fully matches :data:`COMMENT_PATTERN`.
    """
    _check_fmt(fmt)
    limit = COMMENT_MAX_LEN[fmt] if max_len is None else int(max_len)
    if limit < 0:
        raise InputError(f"comment length limit must be >= 0, got {limit}")
    text = re.sub(f"[^{_COMMENT_KEEP}]", " ", to_ascii(raw))
    text = re.sub(r" +", " ", text).strip()
    if fmt == "kuka-krl" and re.match(r"(?i)(END)?FOLD", text):
        text = "_" + text
    return text[:limit].rstrip()


def split_text(text: str, width: int) -> list[str]:
    """Cut a sanitised comment into pieces of at most ``width`` characters, at spaces if possible."""
    pieces: list[str] = []
    rest = text.strip()
    while rest:
        if len(rest) <= width:
            pieces.append(rest)
            break
        cut = rest.rfind(" ", 1, width + 1)
        if cut <= 0:
            cut = width
        pieces.append(rest[:cut].rstrip())
        rest = rest[cut:].lstrip()
    return pieces


# ----------------------------------------------------------------------------------------------
# numbers


def writer_settings(joints_deg: np.ndarray, spec, *, controller: str, frames=(),
                    default_decimals: int, default_max_lines: int | None = None,
                    cartesian: bool = False):
    """What every writer checks first: the joints, the spec, the frame numbers it writes.

    Parameters
    ----------
    frames
        ``(what, value, (lo, hi))`` per frame number the controller takes.
    cartesian
        The writer can write Cartesian targets; a ``positions="cartesian"`` spec is refused
        otherwise (never written silently as joint targets).

    Returns
    -------
    (q (n, 6) float, decimals, max_lines)
    """
    q = check_joints(joints_deg)
    spec.validated(len(q))
    if spec.positions == "cartesian" and not cartesian:
        raise InputError(f"the {controller} writer does not write Cartesian targets yet; use "
                         "positions='joint'")
    for what, value, (lo, hi) in frames:
        if int(value) != value or not lo <= value <= hi:
            raise InputError(f"{controller} {what} must be {lo}..{hi}, got {value}")
    decimals = default_decimals if spec.decimals is None else int(spec.decimals)
    max_lines = default_max_lines if spec.max_lines is None else int(spec.max_lines)
    return q, decimals, max_lines


def finish_program(key: str, name: str, texts: dict, *, programs, written, bounds,
                   decimals: int, warnings: list[str], user_T_tcp=None, branch=None,
                   joint_window_deg=None):
    """Write every file of a program atomically and describe it: the end of every writer.

    ``texts`` maps each path to its text, the main program first (the file
    :func:`program_file` chose: the path asked for, or ``folder/NAME``); ``written`` (n, 6) are
    the joint values as the text holds them (a Cartesian program: the joints it was given);
    ``bounds`` the (start, end) points of each motion program; ``user_T_tcp`` (n, 4, 4),
    ``branch`` (n,) and ``joint_window_deg`` (n, 6, 2) what a Cartesian program holds as written
    (None for joint programs).
    """
    counts: dict = {}
    paths = write_files({p: _counted(t, counts, p) for p, t in texts.items()}, encoding="ascii")
    # a Cartesian program's read-back does not use them (its float32 joints are those of the
    # float32 poses): made by rows when asked for
    float32 = (_float32_of(written) if user_T_tcp is None
               else RowArray(_float32_of, [written], (6,)))
    return WrittenProgram(
        fmt=key, name=name, paths=paths, programs=programs, joints_deg=written,
        joints_float32_deg=float32,
        line_counts=[counts[p] for p in texts],
        points_per_program=[e - s for s, e in bounds], decimals=decimals, warnings=warnings,
        user_T_tcp=user_T_tcp, branch=branch, joint_window_deg=joint_window_deg)


def _float32_of(joints: np.ndarray) -> np.ndarray:
    """(k, 6) float64: the joints as a controller storing 32-bit floats holds them."""
    return joints.astype(np.float32).astype(np.float64)


def _counted(text, counts: dict, key):
    """``text`` as :func:`ofpcomp.base.write_files` takes it (a str, a callable making one, or
    pieces), its lines counted into ``counts[key]`` as it is written."""
    def pieces():
        counts[key] = 0
        made = text() if callable(text) else text
        for piece in [made] if isinstance(made, str) else made:
            counts[key] += piece.count("\n")
            yield piece
    return pieces()


def code_part(line: str, comment: str) -> str:
    """``line`` up to its comment marker ``comment`` (KRL ``;``, RAPID ``!``); a marker inside
    double quotes does not count."""
    if '"' not in line:
        cut = line.find(comment)
        return line if cut < 0 else line[:cut]
    out, quoted = [], False
    for ch in line:
        if ch == '"':
            quoted = not quoted
        elif ch == comment and not quoted:
            break
        out.append(ch)
    return "".join(out)


def check_joints(joints_deg: np.ndarray) -> np.ndarray:
    """Validate a joint array: ``(n, 6)`` finite floats with n >= 1.

    Parameters
    ----------
    joints_deg
        (n, 6) float, controller joints in degrees.

    Returns
    -------
    numpy.ndarray
        (n, 6) float64 copy.
    """
    q = np.array(joints_deg, dtype=np.float64)
    if q.ndim == 1 and q.shape[0] == 6:
        q = q[None, :]
    if q.ndim != 2 or q.shape[1] != 6 or q.shape[0] < 1:
        raise InputError(f"joints must be an (n, 6) array with n >= 1, got shape {q.shape}")
    bad = ~np.isfinite(q).all(axis=1)
    if bad.any():
        idx = np.flatnonzero(bad)[:5] + 1
        raise InputError(f"joint values are not finite at point(s) {', '.join(map(str, idx))}")
    return q


#: largest TCP speed any writer puts in a program (mm/s): 100 m/s is beyond every robot (the
#: cell's ``max_tcp_speed_mm_s`` bounds a real program far lower); above it a value is a unit
#: error, and FANUC whole mm/sec or a RAPID ``\\V:=`` could not hold it as written
MAX_PROGRAM_SPEED_MM_S = POLICY.max_program_speed_mm_s


def per_point(value: float | np.ndarray, n: int, what: str,
              hi: float = MAX_PROGRAM_SPEED_MM_S) -> np.ndarray:
    """Broadcast a scalar or ``(n,)`` array of positive finite numbers <= ``hi`` to ``(n,)``
    float; InputError names the first point (1-based) out of range."""
    v = np.asarray(value, dtype=np.float64)
    if v.ndim == 0:
        v = np.full(n, float(v))
    if v.shape != (n,):
        raise InputError(f"{what} must be a number or one value per point ({n}), got shape {v.shape}")
    bad = ~((v > 0) & (v <= hi))
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InputError(f"{what} must be positive, finite and at most {hi:g} at every point; "
                         f"point {i + 1} has {v[i]:g}")
    return v


def round_fixed(values: np.ndarray, decimals: int) -> np.ndarray:
    """Round to ``decimals`` decimals and turn -0.0 into 0.0 (so no ``-0.000`` is written)."""
    return np.round(np.asarray(values, dtype=np.float64), decimals) + 0.0


def format_fixed(values: np.ndarray, decimals: int, drop_leading_zero: bool = False) -> np.ndarray:
    """Fixed-point strings of an array, vectorized.

    Parameters
    ----------
    values
        (...) float.
    decimals
        Digits after the point (always written, so every value has a ``.``).
    drop_leading_zero
        Write ``.041`` / ``-.041`` for 0 < |v| < 1 as the FANUC controller does (an exact zero is
        written ``0.000``, as in controller exports).

    Returns
    -------
    numpy.ndarray
        (...) str, same shape.
    """
    v = np.asarray(values, dtype=np.float64)
    strings = fixed_strings(v, decimals, drop_leading_zero)
    return np.array(strings, dtype=str).reshape(v.shape)


#: largest |value * 10**decimals| formatted from integers (exact: far below 2**52, see below)
_INT_LIMIT = 2.0 ** 50
_DIGITS = np.frombuffer(b"0123456789", dtype=np.uint8)


def fixed_strings(values: np.ndarray, decimals: int, drop_leading_zero: bool = False,
                  width: int = 0) -> list[str]:
    """Fixed-point strings of an array as a flat list (C order), right-aligned in ``width``.

    The same text as ``"%*s" % (width, "%.<decimals>f" % v)`` after :func:`round_fixed` (with
    :func:`format_fixed`'s ``drop_leading_zero``) for every value, built without a Python call
    per value: the rounded values are ``k / 10**decimals`` with integer ``k = rint(v *
    10**decimals)`` (how :func:`numpy.round` rounds), and for ``|k| < 2**50`` the double closest
    to ``k / 10**decimals`` prints with ``decimals`` decimals as exactly the digits of ``k``
    (its distance to that decimal is below a quarter of ``10**-decimals``), so the characters
    are the digits of ``k`` laid out in a byte matrix. Larger values go through ``%`` formatting.

    Parameters
    ----------
    values
        (...) float, finite.
    decimals
        Digits after the point, 0..9.
    drop_leading_zero
        ``.041`` / ``-.041`` for 0 < |v| < 1 (see :func:`format_fixed`).
    width
        Minimum field width; shorter strings are padded with spaces on the left.

    Returns
    -------
    list of str
        ``values.size`` strings.
    """
    q = round_fixed(values, _checked_decimals(decimals)).ravel()
    if q.size == 0:
        return []
    out = _fixed_matrix(q, int(decimals), drop_leading_zero, width, True, True)
    if out is None:
        return _fixed_strings_slow(q, int(decimals), drop_leading_zero, width)
    text = out.tobytes().replace(b"\0", b"").decode("ascii")
    return text.split("\n")[:-1]


def _checked_decimals(decimals: int) -> int:
    if not 0 <= int(decimals) <= 9:
        raise InputError(f"decimals must be between 0 and 9, got {decimals}")
    return int(decimals)


def fixed_matrix(values: np.ndarray, decimals: int, point: bool = True) -> np.ndarray | None:
    """The :func:`fixed_strings` text of ``values`` as a byte matrix: (n, w) uint8, one row per
    value (C order), right-aligned, NUL (nothing) where a shorter value has no character;
    ``point=False`` (``decimals`` 0): whole numbers without the point, as ``%d`` writes them.
    None where a value is beyond the integer range of :func:`fixed_strings` (the caller
    formats those with ``%``). :func:`render_lines` puts such columns into lines."""
    d = _checked_decimals(decimals)
    if not point and d:
        raise ValueError("point=False is for whole numbers (decimals 0)")
    q = round_fixed(values, d).ravel()
    return _fixed_matrix(q, d, False, 0, point, False)


def _fixed_matrix(q: np.ndarray, d: int, drop_leading_zero: bool, width: int, point: bool,
                  newline: bool) -> np.ndarray | None:
    """The byte matrix of rounded values ``q`` (n,) (see :func:`fixed_strings`), with a last
    ``\n`` column when ``newline``; None beyond the integer range."""
    scale = 10.0 ** d
    if q.size and not (np.isfinite(q).all() and np.abs(q).max() * scale < _INT_LIMIT):
        return None
    k = np.rint(q * scale).astype(np.int64)
    neg = k < 0
    rest = np.abs(k)
    # integer digits: 1 for 0 (written "0"), none when a leading zero is dropped
    ip = rest // (10 ** d)
    nd = np.ones(len(k), dtype=np.int64)
    p = 10
    while (more := ip >= p).any():
        nd += more
        p *= 10
    if drop_leading_zero:
        nd[(ip == 0) & (rest != 0)] = 0
    wide = int(nd.max()) if len(k) else 1
    width = int(width)
    dot = int(point)
    cols = max(width, wide + 1 + dot + d)                # sign, digits, ".", decimals
    # right-aligned byte matrix, one row per value (plus a "\n" column); NUL where nothing
    # is written, spaces in the padding that ``width`` asks for
    out = np.zeros((len(k), cols + int(newline)), dtype=np.uint8)
    out[:, cols - width:cols] = ord(" ")
    if newline:
        out[:, cols] = ord("\n")
    at = cols - d - dot                                  # the point (or past the last digit)
    for c in range(cols - 1, at + dot - 1, -1):          # fraction digits, right to left
        out[:, c] = _DIGITS[rest % 10]
        rest //= 10
    if point:
        out[:, at] = ord(".")
    for j in range(1, wide + 2):                         # integer digits and the sign
        col = out[:, at - j]
        digit = _DIGITS[rest % 10]
        rest //= 10
        col[:] = np.where(nd >= j, digit, np.where(neg & (nd == j - 1), ord("-"), col))
    return out


def string_matrix(strings) -> np.ndarray:
    """(n, w) uint8 of n ASCII strings, left-aligned, NUL-padded (a column of
    :func:`render_lines`)."""
    b = np.asarray(strings).astype("S")
    if b.dtype.itemsize == 0 or not len(b):
        return np.zeros((len(b), 0), np.uint8)
    return b.view(np.uint8).reshape(len(b), b.dtype.itemsize)


def render_lines(pieces: Sequence, n: int) -> str:
    """n records side by side: each piece a literal (str, the same in every record) or an
    (n, w) uint8 byte matrix (:func:`fixed_matrix`, :func:`string_matrix`; NUL = nothing),
    laid next to each other and the NULs removed -- the text ``render_records`` makes of the
    same strings, without a str per value.
    """
    if n == 0:
        return ""
    mats = [np.frombuffer(p.encode("ascii"), np.uint8)[None, :] if isinstance(p, str) else p
            for p in pieces]
    out = np.empty((n, sum(m.shape[1] for m in mats)), np.uint8)
    at = 0
    for m in mats:
        out[:, at:at + m.shape[1]] = m
        at += m.shape[1]
    return out.tobytes().replace(b"\0", b"").decode("ascii")


def _fixed_strings_slow(q: np.ndarray, d: int, drop_leading_zero: bool, width: int) -> list[str]:
    """:func:`fixed_strings` by ``%`` formatting, for values too large for the integer path."""
    fmt = f"%.{d}f." if d == 0 else f"%.{d}f"
    strings = list(map(fmt.__mod__, q.tolist()))
    if drop_leading_zero:
        strings = [s.replace("0.", ".", 1) if 0.0 < abs(x) < 1.0 else s
                   for s, x in zip(strings, q.tolist())]
    if width:
        strings = [s.rjust(width) for s in strings]
    return strings


def fixed_values(values: np.ndarray, decimals: int) -> np.ndarray:
    """The exact values of the :func:`fixed_strings` text, as ``float(text)`` gives them.

    ``float`` returns the double nearest to the decimal ``k * 10**-decimals``; so does the
    correctly rounded division ``k / 10**decimals`` of the exact doubles ``k`` and
    ``10**decimals`` (both exact below 2**53), hence no text needs parsing. Values beyond the
    integer range of :func:`fixed_strings` are parsed from their text.

    Parameters
    ----------
    values
        (...) float, finite.
    decimals
        Digits after the point, 0..9.

    Returns
    -------
    numpy.ndarray
        (...) float, same shape.
    """
    d = int(decimals)
    v = np.asarray(values, dtype=np.float64)
    out = np.empty(v.shape)
    flat, flat_out = v.reshape(-1), out.reshape(-1)
    for sl in chunks(flat.size):  # elementwise: a long path's temporaries stay one chunk's
        flat_out[sl] = _fixed_values(flat[sl], d)
    return out


def _fixed_values(values: np.ndarray, d: int) -> np.ndarray:
    """:func:`fixed_values` of a flat array."""
    q = round_fixed(values, d)
    scale = 10.0 ** d
    if q.size and not (np.isfinite(q).all() and np.abs(q).max() * scale < _INT_LIMIT):
        return parse_fixed(np.array(_fixed_strings_slow(q, d, False, 0)))
    return (np.rint(q * scale) / scale) + 0.0


def parse_fixed(strings: np.ndarray) -> np.ndarray:
    """Exact float values of number strings (as a reader of the text would get them)."""
    s = np.asarray(strings, dtype=str)
    return np.array(list(map(float, s.ravel().tolist())), dtype=np.float64).reshape(s.shape)


def interleave(columns: Sequence[np.ndarray | Sequence]) -> list:
    """Row-major flat list of k equally long columns: ``[c0[0], c1[0], ..., c0[1], ...]``.

    numpy columns become Python scalars (``tolist``), so ``%d`` / ``%s`` format them as
    Python does.
    """
    n = len(columns[0])
    k = len(columns)
    flat: list = [None] * (n * k)
    for j, col in enumerate(columns):
        flat[j::k] = col.tolist() if isinstance(col, np.ndarray) else list(col)
    return flat


def render_records(template: str, columns: Sequence[np.ndarray | Sequence]) -> str:
    """Fill a per-record %-template for every row at once (no Python loop per point).

    Parameters
    ----------
    template
        A %-format string for one record, with one conversion per column.
    columns
        k sequences of length n, in template order.

    Returns
    -------
    str
        The n records concatenated.
    """
    n = len(columns[0])
    if n == 0:
        return ""
    return (template * n) % tuple(interleave(columns))


class Fixed(NamedTuple):
    """Columns of :func:`render_columns` written as :func:`fixed_strings` writes ``values``
    (k,) -- or (k, c): c columns, one per ``%s`` -- with ``decimals``."""

    values: np.ndarray
    decimals: int


_CONVERSION = re.compile(r"(%%|%s|%d)")


def render_columns(template: str, columns: Sequence) -> str:
    """:func:`render_records` of ``template`` (``%s``, ``%d`` and ``%%`` only) and its columns,
    made as byte matrices side by side (:func:`render_lines`: no str per value): a
    :class:`Fixed` column is the text :func:`fixed_strings` gives, a ``%d`` column of whole
    numbers ((k,) or (k, c) for c ``%d``) is written as ``%d`` writes them, a ``%s`` column of
    str as they are. The same text as ``render_records`` of the template and the columns'
    strings."""
    first = columns[0]
    n = len(first.values if isinstance(first, Fixed) else first)
    pieces: list = []
    cols = iter(columns)
    ready: list = []
    for part in _CONVERSION.split(template):
        if part == "%%":
            pieces.append("%")
        elif part in ("%s", "%d"):
            if not ready:
                col = next(cols, None)
                if col is None:
                    raise ValueError("render_columns: fewer columns than the template takes")
                ready = _column_matrices(col, part)
            pieces.append(ready.pop(0))
        elif part:
            pieces.append(part)
    if ready or next(cols, None) is not None:
        raise ValueError("render_columns: more columns than the template takes")
    return render_lines(pieces, n)


def _column_matrices(col, conversion: str) -> list[np.ndarray]:
    """The byte matrices of one :func:`render_columns` column (several for a (k, c) one)."""
    if isinstance(col, Fixed):
        v = np.asarray(col.values, dtype=np.float64)
        c = 1 if v.ndim == 1 else v.shape[1]
        m = fixed_matrix(v, col.decimals)
        if m is None:
            m = string_matrix(fixed_strings(v, col.decimals))
        return list(m.reshape(len(v), c, -1).transpose(1, 0, 2)) if c > 1 else [m]
    a = np.asarray(col)
    if conversion == "%d" and a.dtype.kind in "iu":
        c = 1 if a.ndim == 1 else a.shape[1]
        m = fixed_matrix(a, 0, point=False)
        if m is not None:
            return list(m.reshape(len(a), c, -1).transpose(1, 0, 2)) if c > 1 else [m]
    if a.dtype.kind not in "OUS" or conversion == "%d":
        a = np.array([conversion % v for v in a.tolist()], dtype=object)
    return [string_matrix(a)]


def chunk_bounds(n: int, per_part: int, pass_starts=None, cost=None) -> list[tuple[int, int]]:
    """Split ``range(n)`` into consecutive ``(start, stop)`` parts of at most ``per_part``.

    ``pass_starts`` ((k,) int, optional) are the points a rapid link moves to, where a new pass
    begins. A part then ends just before the last pass start within its limit, so a program
    boundary falls on a rapid link (the tool off the part), not in the middle of a cut; only a
    pass longer than a whole part is cut at the limit. ``cost`` ((n,) int, optional): the lines
    each point takes (a Cartesian KRL point that changes the speed takes two); a part then holds
    at most ``per_part`` lines instead of points.
    """
    if per_part < 1 or (cost is not None and n and int(np.max(cost)) > per_part):
        raise InputError("max_lines leaves no room for a single point per program (the fixed "
                         "lines of a program take it all); raise max_lines")
    starts = np.unique(np.asarray([] if pass_starts is None else pass_starts, dtype=int))
    cum = None if cost is None else np.concatenate([[0], np.cumsum(cost)])
    bounds, s = [], 0
    while s < n:
        e = (min(s + per_part, n) if cum is None
             else int(np.searchsorted(cum, cum[s] + per_part, side="right")) - 1)
        if e < n:
            inside = starts[(starts > s) & (starts <= e)]
            e = int(inside[-1]) if len(inside) else e
        bounds.append((s, e))
        s = e
    return bounds


def part_names(base: str, nparts: int, max_len: int) -> list[str]:
    """Sub-program names ``BASE_001`` ... (three digits, more if there are over 999 parts)."""
    width = max(3, len(str(nparts)))
    return [fit_name(base, f"_{i:0{width}d}", max_len) for i in range(1, nparts + 1)]


# ----------------------------------------------------------------------------------------------
# files


def output_location(path: str | os.PathLike, suffixes: Sequence[str]) -> tuple[Path, str, str]:
    """Where a program goes: ``(folder, requested stem, suffix)``.

    A path with one of the format's ``suffixes`` (case-insensitive) names the main file; any other
    path is a folder (the default suffix ``suffixes[0]`` is used).
    """
    p = Path(path)
    if p.suffix and p.suffix.lower() in {s.lower() for s in suffixes} and not p.is_dir():
        return p.parent, p.stem, p.suffix
    if p.suffix and not p.is_dir():
        raise InputError(
            f"output file suffix {p.suffix!r} does not fit this format; expected "
            f"{' or '.join(sorted({s.lower() for s in suffixes}))} or a folder", file=p)
    return p, "", suffixes[0]


def program_file(key: str, path: str | os.PathLike, suffixes: Sequence[str], spec_name: str, *,
                 max_len: int | None = None, file_is_name: str = ""
                 ) -> tuple[Path, str, str, str, list[str]]:
    """The main file and the program name: ``(folder, file stem, suffix, name, notes)``.

    The rule every writer follows (docs/architecture.md, "Program files"): a path that names a file
    is written under exactly that name, or refused - never under another name.

    * ``path`` is a folder: the program name is ``sanitize_name(spec_name)`` and the main file is
      ``folder/NAME + suffixes[0]``.
    * ``path`` names a file and the controller needs the file name to be the program name
      (``file_is_name`` says why: FANUC ``/PROG``, KRL ``DEF``): the program name is the file
      stem (upper-cased for FANUC; ``spec_name`` is not used). A stem that is not a valid program
      name (``37-le``, ``my prog``, a keyword, too long) raises InputError naming the file it
      could be written as.
    * ``path`` names a file and the program name is free (RAPID modules): the name is
      ``sanitize_name(spec_name or stem)``; one that differs from the stem (other than in case)
      is said in ``notes``.

    Raises
    ------
    InputError
        A suffix that does not fit the format (:func:`output_location`), or a file name that
        cannot be the program name.
    """
    folder, stem, suffix = output_location(path, suffixes)
    if not stem:
        name = sanitize_name(spec_name, key, max_len)
        return folder, name, suffix, name, []
    if file_is_name:
        name = sanitize_name(stem, key, max_len)
        if name.upper() != stem.upper():
            raise InputError(f"{stem!r} cannot be a {key} program name ({file_is_name}; letters, "
                             f"digits and _, starting with a letter, at most "
                             f"{max_len or NAME_MAX_LEN[key]} characters, no keyword): "
                             f"write to {folder / (name + suffix)} instead", file=path)
        return folder, stem, suffix, name, []
    name = sanitize_name(spec_name or stem, key, max_len)
    notes = [] if name.upper() == stem.upper() else [
        f"{key}: {Path(path).name} holds program {name!r} (the name inside follows the "
        f"controller's naming rules; the file keeps the name asked for)"]
    return folder, stem, suffix, name, notes


def read_text(path: str | os.PathLike) -> list[str]:
    """Lines of a program file (any newline convention), for the readers.

    UTF-8 (a byte-order mark is dropped), else latin-1 (never fails); a missing file raises
    :class:`~ofpcomp.base._errors.InputError`.
    """
    return _lines_of(read_bytes(path))


def read_bytes(path: str | os.PathLike) -> bytes:
    """The bytes of a program file; InputError (missing, a folder, unreadable) naming it."""
    p = Path(path)
    try:
        return p.read_bytes()
    except FileNotFoundError as exc:
        raise InputError("file not found", file=p) from exc
    except IsADirectoryError as exc:
        raise InputError("expected a program file, got a folder", file=p) from exc
    except OSError as exc:
        raise InputError(f"cannot read file: {exc.strerror}", file=p) from exc


def _lines_of(data: bytes) -> list[str]:
    """:func:`read_text`'s lines of a file's bytes."""
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = data.decode("latin-1")
    del data  # a long program's bytes let go before its lines are made beside its text
    return text.splitlines()


def text_lines(data: bytes) -> Sequence[str]:
    """:func:`read_text`'s lines of a file's bytes: a :class:`ByteLines` (no str per line) for
    ASCII text with ``\n`` line breaks only, else the list."""
    return ByteLines(data) if data.isascii() and not _OTHER_BREAKS.search(data) else \
        _lines_of(data)


#: line breaks ``str.splitlines`` knows besides ``\n`` in ASCII text (a text holding none of
#: them, nor a non-ASCII byte, has exactly its ``\n``-separated lines)
_OTHER_BREAKS = re.compile(rb"[\r\x0b\x0c\x1c-\x1e]")


class ByteLines(Sequence):
    """The lines of an ASCII text with ``\\n`` line breaks only, kept as its bytes and the
    offsets of its lines (16 bytes a line, no str per line): ``len``, ``lines[i]`` (a str),
    ``lines[a:b]`` (a ByteLines sharing the bytes) and iteration (the strs, a block at a time)
    give what the list ``text.splitlines()`` gives."""

    BLOCK = 4096

    def __init__(self, data: bytes, starts: np.ndarray | None = None,
                 ends: np.ndarray | None = None):
        self.data = data
        if starts is None or ends is None:
            nl = np.flatnonzero(np.frombuffer(data, np.uint8) == 10)
            starts, ends = np.r_[0, nl + 1], np.r_[nl, len(data)]
            if not data or data.endswith(b"\n"):   # splitlines makes no empty last line
                starts, ends = starts[:-1], ends[:-1]
        self.starts, self.ends = starts, ends

    def __len__(self) -> int:
        return len(self.starts)

    def __getitem__(self, i):
        if isinstance(i, slice):
            if i.step not in (None, 1):
                return list(self)[i]
            return ByteLines(self.data, self.starts[i], self.ends[i])
        return self.data[self.starts[i]:self.ends[i]].decode("ascii")

    def __iter__(self):
        for s in range(0, len(self), self.BLOCK):
            e = min(s + self.BLOCK, len(self))
            yield from self.data[self.starts[s]:self.ends[e - 1]].decode("ascii").split("\n")


def find_sibling(folder: Path, stem: str, suffixes: Sequence[str]) -> Path | None:
    """A file ``stem + suffix`` in ``folder`` matching name and suffix case-insensitively."""
    for suf in suffixes:
        cand = folder / f"{stem}{suf}"
        if cand.is_file():
            return cand
    want = {f"{stem}{s}".lower() for s in suffixes}
    try:
        for entry in folder.iterdir():
            if entry.name.lower() in want and entry.is_file():
                return entry
    except OSError:
        return None
    return None


class LineRecords:
    """The lines a one-line pattern matches whole, found in one regex pass over the text (the
    readers' fast paths: a long program's motion lines or data declarations at once).

    ``pattern`` must be compiled with ``re.M``, anchored ``^...$`` and match no newline.

    Attributes
    ----------
    index
        (k,) int, 0-based index in ``lines`` of each matched line, ascending.
    groups
        The pattern's groups: one list of k strings (None where the group did not take part)
        per group.
    others
        0-based indices (ascending) of the lines taken that the pattern does not match.
    """

    def __init__(self, pattern: re.Pattern, lines: Sequence[str], take=None):
        if take is None:
            taken = np.arange(len(lines), dtype=np.int64)
            parts = pattern.split("\n".join(lines))
        else:
            taken = np.asarray(take, dtype=np.int64).reshape(-1)
            parts = pattern.split("\n".join([lines[i] for i in taken.tolist()]))
        g = pattern.groups + 1
        gaps = parts[::g]
        at = np.cumsum(list(map(str.count, gaps[:-1], ["\n"] * (len(gaps) - 1))),
                       dtype=np.int64)
        self.index = taken[at] if len(at) else np.zeros(0, np.int64)
        self.groups = [parts[1 + j::g] for j in range(g - 1)]
        other = np.ones(len(taken), bool)
        other[at] = False
        self.others = taken[other].tolist()

    def __len__(self) -> int:
        return len(self.index)


def choose(mask: np.ndarray, yes: str, no: str) -> np.ndarray:
    """(k,) str: ``yes`` where ``mask`` (k,) else ``no``, as narrow a string type as a list of
    the values chosen would give (a column of ``%`` alone is ``<U1``, as the line readers'
    lists make it)."""
    mask = np.asarray(mask, bool)
    if mask.all() or not mask.any():
        return np.full(len(mask), yes if mask.all() else no)
    return np.where(mask, yes, no)


def float_column(strings: Sequence[str]) -> np.ndarray:
    """(k,) float of number strings as Python's ``float`` reads them (1e400 is inf)."""
    return np.fromiter(map(float, strings), dtype=np.float64, count=len(strings))


#: a number as the readers accept it: ``1``, ``-1.5``, ``.041``, ``-.000``, ``1.``, ``9E+09``
NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
