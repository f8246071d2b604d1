"""ABB RAPID modules (.mod): the writer (the reader: :mod:`ofpcomp.post._abb_rapid_reader`).

Written layout (docs/formats.md 3.2)::

    MODULE BLADE
        ! blade 7
        ! ofpcomp: controller joints (deg); MoveAbsJ = joint interpolation
        LOCAL CONST jointtarget jt1:=[[12.34568,-40,...],[9E+09,9E+09,9E+09,9E+09,9E+09,9E+09]];
        ...
        PROC BLADE_path()
            MoveAbsJ jt1, v50, fine, tool0\\WObj:=wobj0;
            MoveAbsJ jt2, v50\\V:=37.5, z1, tool0\\WObj:=wobj0;
            ...
        ENDPROC
    ENDMODULE

Cartesian programs (``ProgramSpec.positions == "cartesian"``, :func:`_write_cartesian`):
robtargets (the TCP in the work object, quaternion scalar first, confdata cf1/cf4/cf6 from the
joints and cfx from the branch -- :mod:`ofpcomp.post._cartesian`), ``PERS tooldata`` /
``wobjdata`` from the cell, declared ``speeddata`` per distinct speed, MoveJ to the first point
and to rapid points, MoveL on the cutting points, and a ``PROC main()``. The reader reads
MoveAbsJ, MoveL and MoveJ with the data of the modules it reads (docs/formats.md 3.2).

``jointtarget`` = ``[[robax 1..6],[extax a..f]]`` in degrees, unused external axes ``9E+09``.
The speed is the smallest predefined ``speeddata`` at or above the wanted TCP speed with the exact
value in ``\\V`` (MoveAbsJ's TCP speed argument) when they differ; the zone is a predefined
``z<zone_mm>`` (``fine`` at the first and last point and when ``cnt`` is None). Data are
``LOCAL`` so split modules can reuse ``jt1``...; the routine is ``<module>_path`` (not ``main``:
the module is loaded beside the cell's own main module), hence program names are cut to 27
characters. Past ``max_lines`` (default 5000, RoboDK's IRC5 figure) the program is split (at a
rapid link where one fits, ``ProgramSpec.pass_starts``) into modules ``NAME_001`` ... whose ``NAME_001_path`` the main module's ``NAME_path`` calls in order.
"""

from __future__ import annotations

import os
from functools import partial
from pathlib import Path

import numpy as np

from ofpcomp.base import InputError, chunks, release_freed_memory
from ofpcomp.post._program import ProgramSpec, RowArray, WrittenProgram
from ofpcomp.post._cartesian import (abb_cfx, abb_quadrant_windows, abb_quadrants,
    branch_of_abb_cfx, check_branch_flip, pose_from_parts, quaternion_to_rotation,
    rotation_to_quaternion)
from ofpcomp.post._common import (Fixed, chunk_bounds, finish_program, fit_name, fixed_strings,
    fixed_values, part_names, per_point, program_file, render_columns, render_records,
    sanitize_comment,
    sanitize_name, split_text, writer_settings)
from ofpcomp.post._abb_rapid_reader import ROUTINE_SUFFIX, SPEEDS, read

KEY = "abb-rapid"
SUFFIXES = (".mod", ".MOD")
DESCRIPTION = ("ABB RAPID (.mod): robtargets, MoveL / MoveJ with declared speeddata "
               "(Cartesian), or jointtargets, MoveAbsJ with \\V speeds (joint)")
DEFAULT_DECIMALS = 5
#: lines per module before splitting (RoboDK's IRC5 figure)
DEFAULT_MAX_LINES = 5000
#: module names leave room for the "_path" routine suffix within RAPID's 32 characters
NAME_LEN = 27
#: predefined zonedata z<N> (mm) (the speeddata: :data:`~ofpcomp.post._abb_rapid_reader.SPEEDS`)
ZONES = (0, 1, 5, 10, 15, 20, 30, 40, 50, 60, 80, 100, 150, 200)
EXTAX = "[9E+09,9E+09,9E+09,9E+09,9E+09,9E+09]"
COMMENT_WIDTH = 76
_NOTE = "! ofpcomp: controller joints in degrees; MoveAbsJ interpolates in joint space"


def _speed_args(speed: np.ndarray) -> list[str]:
    """``v50`` or ``v50\\V:=37.5`` per point (worked out once per distinct speed)."""
    table = np.array(SPEEDS, dtype=np.float64)
    distinct, inverse = np.unique(speed, return_inverse=True)
    text = fixed_strings(distinct, 3)             # the \\V value as written (mm/s, 3 decimals)
    value = fixed_values(distinct, 3)
    if (value <= 0).any():
        raise InputError("RAPID speeds must be at least 0.001 mm/s")
    idx = np.minimum(np.searchsorted(table, value), len(table) - 1)
    args = []
    for t, v, base in zip(text, value.tolist(), table[idx].tolist()):
        name = f"v{int(base)}"
        args.append(name if base == v else f"{name}\\V:={t.rstrip('0').rstrip('.')}")
    return np.array(args, dtype=object)[inverse.ravel()].tolist()


def _module(mod: str, comments: list[str], body: str) -> str:
    head = [f"MODULE {mod}"] + [f"    ! {c}" for c in comments] + [f"    {_NOTE}"]
    return "\n".join(head) + "\n" + body + "ENDMODULE\n"


def main_file(path, name: str = "") -> tuple[Path, str, str, str, list[str]]:
    """``(folder, file stem, suffix, program name, notes)`` of a program written to ``path``
    (:func:`ofpcomp.post._common.program_file`; InputError where the writer would refuse)."""
    return program_file(KEY, path, SUFFIXES, name, max_len=NAME_LEN)


def write(joints_deg: np.ndarray, spec: ProgramSpec, path: str | os.PathLike) -> WrittenProgram:
    """Write a RAPID program module (split into modules past ``max_lines``).

    Parameters
    ----------
    joints_deg
        (n, 6) float, controller joints in degrees.
    spec
        Program settings, see :class:`~ofpcomp.post._program.ProgramSpec` (``tool_name``,
        ``wobj_name``, ``speed_mm_s``, ``cnt`` + ``zone_mm``).
    path
        Main .mod file or output folder.

    Returns
    -------
    WrittenProgram
    """
    q, decimals, max_lines = writer_settings(joints_deg, spec, controller="RAPID",
                                             default_decimals=DEFAULT_DECIMALS,
                                             default_max_lines=DEFAULT_MAX_LINES, cartesian=True)
    n = len(q)
    if spec.zone_mm not in ZONES:
        raise InputError(f"RAPID zone_mm must be a predefined zone {ZONES}, got {spec.zone_mm}")
    if spec.positions == "cartesian":
        return _write_cartesian(q, spec, path, max_lines)
    speed = per_point(spec.speed_mm_s, n, "speed_mm_s")
    warnings: list[str] = []
    if speed.max() > SPEEDS[-1]:
        warnings.append(f"abb-rapid: speeds above {SPEEDS[-1]} mm/s (max {speed.max():g})")

    folder, stem, suffix, name, notes = main_file(path, spec.name)
    warnings += notes
    tool = sanitize_name(spec.tool_name or "tool0", KEY)
    wobj = sanitize_name(spec.wobj_name or "wobj0", KEY)
    comments = split_text(sanitize_comment(spec.comment, KEY, 3 * COMMENT_WIDTH), COMMENT_WIDTH)

    written = fixed_values(q, decimals)
    speeds = _speed_args(speed)
    zones = np.full(n, "fine" if spec.cnt is None else f"z{spec.zone_mm:g}", dtype=object)
    zones[0] = zones[-1] = "fine"
    tail = f", {tool}\\WObj:={wobj};\n"

    overhead = 5 + len(comments)  # MODULE, note, PROC, ENDPROC, ENDMODULE
    bounds = chunk_bounds(n, (max_lines - overhead) // 2, spec.pass_starts)
    decl_tpl = "    LOCAL CONST jointtarget jt%d:=[[%s,%s,%s,%s,%s,%s]," + EXTAX + "];\n"

    def module(mod: str, s: int, e: int) -> str:
        idx = np.arange(1, e - s + 1)
        decls = render_columns(decl_tpl, [idx, Fixed(q[s:e], decimals)])
        moves = render_columns("        MoveAbsJ jt%d, %s, %s" + tail.replace("%", "%%"),
                               [idx, speeds[s:e], zones[s:e]])
        proc = f"    PROC {mod}{ROUTINE_SUFFIX}()\n{moves}    ENDPROC\n"
        return _module(mod, comments, decls + proc)

    texts: dict[Path, str] = {}
    if len(bounds) == 1:
        programs = [name]
        texts[folder / f"{stem}{suffix}"] = module(name, 0, n)
    else:
        subs = part_names(name, len(bounds), NAME_LEN)
        programs = [name] + subs
        calls = "".join(f"        {s}{ROUTINE_SUFFIX};\n" for s in subs)
        texts[folder / f"{stem}{suffix}"] = _module(
            name, comments, f"    PROC {name}{ROUTINE_SUFFIX}()\n{calls}    ENDPROC\n")
        for (s, e), sub in zip(bounds, subs):  # made when written: one module's text at a time
            texts[folder / f"{sub}{suffix}"] = partial(module, sub, s, e)
        warnings.append(f"abb-rapid: {n} points split into {len(bounds)} modules of at most "
                        f"{max(e - s for s, e in bounds)} points, called by "
                        f"{name}{ROUTINE_SUFFIX}")
    return finish_program(KEY, name, texts, programs=programs, written=written,
                          bounds=bounds, decimals=decimals, warnings=warnings)


# ----------------------------------------------------------------------------------------------
# Cartesian writer

#: decimals of robtarget / tooldata / wobjdata positions (mm): 1e-4 mm; RAPID ``num`` is a
#: 32-bit float (RAPID reference "num"), 1.2e-4 mm resolution at 1.5 m
MM_DECIMALS = 4
#: quaternion decimals: 1e-8 moves a 250 mm tool by 5e-6 mm; RoboDK's IRC5 post writes 8 too
QUAT_DECIMALS = 8
#: v_ori (deg/s), v_leax (mm/s), v_reax (deg/s) of the declared speeddata: the values of every
#: predefined v5 .. v7000 (RAPID reference "speeddata", predefined data)
SPEED_REST = "500,5000,1000"
#: speeddata v_tcp decimals (mm/s)
SPEED_DECIMALS = 3
_CART_NOTE = ("! ofpcomp: robtargets = TCP in the work object (mm, quaternion q1 = w first); "
              "confdata cf1,cf4,cf6 = quadrants of axes 1,4,6, cfx = arm configuration")


def _pose_text(T: np.ndarray, outer: bool = True) -> list[str]:
    """``[[x,y,z],[q1,q2,q3,q4]]`` (pose data) of poses (k, 4, 4), one string each (without
    the outer brackets, as a robtarget holds them, when ``outer`` is False)."""
    return _parts_text(_pose_parts(T), outer)


def _pose_parts(T: np.ndarray, written: bool = False) -> np.ndarray:
    """(k, 7) ``x, y, z, q1..q4`` of poses (k, 4, 4) (quaternion scalar first), before
    rounding (as written, :func:`_written_parts`, when ``written``: the same text, since
    :func:`~ofpcomp.post._common.fixed_strings` of a written value is its text); each row from
    its pose alone, chunk by chunk."""
    T = np.asarray(T, dtype=np.float64).reshape(-1, 4, 4)
    out = np.empty((len(T), 7))
    for s in chunks(len(T)):
        out[s, :3] = T[s, :3, 3]
        out[s, 3:] = rotation_to_quaternion(T[s, :3, :3])
        if written:
            out[s] = _written_parts(out[s])
    return out


def _parts_text(v: np.ndarray, outer: bool = True) -> list[str]:
    """The pose data text (:func:`_pose_text`) of rows ``x, y, z, q1..q4`` (k, 7)."""
    k = len(v)
    xyz = np.array(fixed_strings(v[:, :3], MM_DECIMALS), dtype=object).reshape(k, 3)
    quat = np.array(fixed_strings(v[:, 3:], QUAT_DECIMALS), dtype=object).reshape(k, 4)
    form = "[[%s,%s,%s],[%s,%s,%s,%s]]\n" if outer else "[%s,%s,%s],[%s,%s,%s,%s]\n"
    return render_records(form, [xyz[:, j] for j in range(3)] + [quat[:, j] for j in range(4)]
                          ).splitlines()


def _written_parts(v: np.ndarray) -> np.ndarray:
    """(k, 7) the numbers of rows ``x, y, z, q1..q4`` as :func:`_parts_text` writes them."""
    return np.column_stack([fixed_values(v[:, :3], MM_DECIMALS),
                            fixed_values(v[:, 3:], QUAT_DECIMALS)])


def _parts_pose(v: np.ndarray) -> np.ndarray:
    """(k, 4, 4) poses of written rows ``x, y, z, q1..q4`` (k, 7), the quaternion normalised
    as the controller normalises it."""
    v = np.asarray(v, dtype=np.float64).reshape(-1, 7)
    return pose_from_parts(v[:, :3], quaternion_to_rotation(v[:, 3:]))


def _speed_texts(speed: np.ndarray) -> np.ndarray:
    """(n,) object: the speeddata v_tcp text of every point (:data:`SPEED_DECIMALS`, trailing
    zeros and point dropped), made once per distinct value (its bits)."""
    bits = np.ascontiguousarray(speed, dtype=np.float64).view(np.int64)
    distinct, inverse = np.unique(bits, return_inverse=True)
    text = fixed_strings(distinct.view(np.float64), SPEED_DECIMALS)
    return np.array([t.rstrip("0").rstrip(".") for t in text], dtype=object)[inverse.ravel()]


def _frame_data(spec: ProgramSpec, name: str) -> tuple[str, str, list[str]]:
    """(tool name, work object name, PERS declarations) of a Cartesian program.

    A frame the spec gives is declared in the program (``PERS tooldata <name>_tool``,
    ``PERS wobjdata <name>_wobj`` unless ``tool_name`` / ``wobj_name`` are given); a frame it
    does not give is the controller's ``tool_name`` / ``wobj_name`` (default tool0 / wobj0).
    """
    decls = []
    tool = sanitize_name(spec.tool_name or (fit_name(name, "_tool", 32)
                                           if spec.flange_T_tcp is not None else "tool0"), KEY)
    wobj = sanitize_name(spec.wobj_name or (fit_name(name, "_wobj", 32)
                                           if spec.base_T_user is not None else "wobj0"), KEY)
    for given, data, builtin in ((spec.flange_T_tcp, tool, "tool0"),
                                 (spec.base_T_user, wobj, "wobj0")):
        if given is not None and data.lower() == builtin:
            raise InputError(f"RAPID {builtin} is the controller's predefined "
                             f"{'tool (the flange)' if builtin == 'tool0' else 'work object'} "
                             "and cannot be declared: name the program's own "
                             f"({'tool_name' if builtin == 'tool0' else 'wobj_name'})")
    if spec.flange_T_tcp is not None:
        T = np.asarray(spec.flange_T_tcp, float)[None]
        cog = fixed_strings(T[0, :3, 3] / 2.0, 1)
        decls += ["    ! loaddata: mass from the cell, centre of gravity halfway to the TCP "
                  "(an estimate: identify the load on the robot, LoadIdentify)",
                  f"    PERS tooldata {tool}:=[TRUE,{_pose_text(T)[0]},[{spec.tool_mass_kg:g},"
                  f"[{','.join(cog)}],[1,0,0,0],0,0,0]];"]
    if spec.base_T_user is not None:
        T = np.asarray(spec.base_T_user, float)[None]
        decls.append(f"    PERS wobjdata {wobj}:=[FALSE,TRUE,\"\",{_pose_text(T)[0]},"
                     "[[0,0,0],[1,0,0,0]]];")
    return tool, wobj, decls


def _write_cartesian(q: np.ndarray, spec: ProgramSpec, path, max_lines: int) -> WrittenProgram:
    """The Cartesian program (``spec.positions == "cartesian"``): robtargets in the work object,
    MoveJ to the first point and to rapid points, MoveL on the cutting points, declared
    speeddata per distinct speed, ``PROC main()``.

    Exact stops (``fine``): the first and last point, every MoveJ target and the point before it
    (a pass starts and ends where it is programmed), all points when ``cnt`` is None; else the
    predefined ``z<zone_mm>``. ``ConfJ\\On`` / ``ConfL\\On`` (the controller's defaults, written
    out): the robot stops rather than reach a target in another configuration.
    """
    n = len(q)
    branch = check_branch_flip(spec.branch, q, "RAPID")
    cf = abb_quadrants(q).astype(np.int16)   # -4..3: what the windows of the read-back keep
    cfx = abb_cfx(branch)
    speed = per_point(spec.speed_mm_s, n, "speed_mm_s")
    joint = np.zeros(n, dtype=bool) if spec.rapid is None else np.asarray(spec.rapid, bool).copy()
    joint[0] = True
    fine = joint | np.r_[joint[1:], True] | (spec.cnt is None)
    zones = np.where(fine, "fine", f"z{spec.zone_mm:g}").astype(object)

    folder, stem, suffix, name, notes = main_file(path, spec.name)
    warnings = list(notes)
    comments = split_text(sanitize_comment(spec.comment, KEY, 3 * COMMENT_WIDTH), COMMENT_WIDTH)
    tool, wobj, frame_decls = _frame_data(spec, name)
    tail = f", {tool}\\WObj:={wobj};\n".replace("%", "%%")

    # (n, 7) x, y, z, q1..q4 as written: the quaternions once, the text and the poses of them
    parts = _pose_parts(spec.user_T_tcp, written=True)
    v_text = _speed_texts(speed)
    release_freed_memory()  # the conversions' chunk temporaries, before the texts are made
    kind = np.where(joint, "MoveJ", "MoveL").astype(object)

    def head(mod: str, main: bool) -> list[str]:
        return ([f"MODULE {mod}"] + [f"    ! {c}" for c in comments] + [f"    {_CART_NOTE}"]
                + (frame_decls if main else []))

    def module(mod: str, s: int, e: int, main: bool) -> str:
        idx = np.arange(1, e - s + 1)
        distinct, first, inverse = np.unique(v_text[s:e].astype(str), return_index=True,
                                             return_inverse=True)
        order = np.argsort(first)                       # speeds numbered as they first appear
        number = np.empty(len(order), dtype=np.int64)
        number[order] = np.arange(1, len(order) + 1)
        speed_decls = render_records(
            "    LOCAL CONST speeddata vofp%d:=[%s," + SPEED_REST + "];\n",
            [np.arange(1, len(order) + 1), distinct[order].astype(object)])
        targets = render_columns(      # the pose and confdata texts of this module only
            "    LOCAL CONST robtarget p%d:=[[%s,%s,%s],[%s,%s,%s,%s],[%d,%d,%d,%d]," + EXTAX
            + "];\n", [idx, Fixed(parts[s:e, :3], MM_DECIMALS),
                        Fixed(parts[s:e, 3:], QUAT_DECIMALS), cf[s:e], cfx[s:e]])
        moves = render_columns("        %s p%d, vofp%d, %s" + tail,
                               [kind[s:e], idx, number[inverse.ravel()], zones[s:e]])
        calls = f"    PROC main()\n        {mod}{ROUTINE_SUFFIX};\n    ENDPROC\n" if main else ""
        proc = (f"    PROC {mod}{ROUTINE_SUFFIX}()\n        ConfJ\\On;\n        ConfL\\On;\n"
                f"{moves}    ENDPROC\n")
        return "\n".join(head(mod, main)) + "\n" + speed_decls + targets + calls + proc + \
            "ENDMODULE\n"

    # lines: a robtarget and a move per point, a speeddata per new speed run (a bound of the
    # distinct speeds of a module)
    runs = np.r_[True, v_text[1:] != v_text[:-1]]
    overhead = 8 + len(comments) + len(frame_decls) + 1   # MODULE, note, main(3), PROC, Conf*2,
    bounds = chunk_bounds(n, max_lines - overhead, spec.pass_starts, cost=2 + runs)   # ENDPROC..
    texts: dict[Path, str] = {}
    if len(bounds) == 1:
        programs = [name]
        texts[folder / f"{stem}{suffix}"] = partial(module, name, 0, n, True)
    else:
        subs = part_names(name, len(bounds), NAME_LEN)
        programs = [name] + subs
        calls = "".join(f"        {s}{ROUTINE_SUFFIX};\n" for s in subs)
        texts[folder / f"{stem}{suffix}"] = "\n".join(head(name, True)) + "\n" + (
            f"    PROC main()\n        {name}{ROUTINE_SUFFIX};\n    ENDPROC\n"
            f"    PROC {name}{ROUTINE_SUFFIX}()\n{calls}    ENDPROC\nENDMODULE\n")
        for (s, e), sub in zip(bounds, subs):  # made when written: one module's text at a time
            texts[folder / f"{sub}{suffix}"] = partial(module, sub, s, e, False)
        warnings.append(f"abb-rapid: {n} points split into {len(bounds)} modules of at most "
                        f"{max(e - s for s, e in bounds)} points, called by "
                        f"{name}{ROUTINE_SUFFIX}")
    return finish_program(KEY, name, texts, programs=programs, written=q, bounds=bounds,
                          decimals=QUAT_DECIMALS, warnings=warnings,
                          user_T_tcp=RowArray(_parts_pose, [parts], (4, 4)),
                          branch=branch_of_abb_cfx(cfx),
                          joint_window_deg=RowArray(abb_quadrant_windows, [cf], (6, 2)))


