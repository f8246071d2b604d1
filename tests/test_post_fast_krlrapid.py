"""The fast paths of the KRL and RAPID readers agree with the line readers they bypass.

KRL reads the .dat declarations and the .src motion / speed lines in the writer's layout in one
regex pass each (``_DAT_POS``, ``_DAT_AXIS``, ``_SRC_PLAIN``); RAPID its plain robtarget
declarations and MoveL / MoveJ lines (``_RT_PLAIN``, ``_MOVE_PLAIN``). With those patterns
switched off every line goes through the line reader, and the result (points, settings,
warnings, errors with file and line) must be the same -- for written programs, split and
unsplit, edited variants of them (bad numbers, NaN, 1e400, missing fields, truncated files,
frames that change, declarations twice) and the files other tools write (tests/data).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from ofpcomp.base import InputError, xyzwpr_to_matrix
from ofpcomp.model import Chain, branch_index
from ofpcomp.post import ProgramSpec, read_program, write_program
from ofpcomp.post import _abb_rapid_reader as abb_rapid
from ofpcomp.post import _kuka_krl as kuka_krl
from ofpcomp.post._common import LineRecords, read_text
from ofpcomp.post._program import RowArray

DATA = Path(__file__).parent / "data"


def _never(pattern: re.Pattern) -> re.Pattern:
    """A pattern with as many groups as ``pattern`` that matches nothing."""
    return re.compile(r"(?!)" + "()" * pattern.groups, re.M)


def _general_only(m):
    for mod, names in ((kuka_krl, ("_SRC_PLAIN", "_DAT_POS", "_DAT_AXIS")),
                       (abb_rapid, ("_RT_PLAIN", "_MOVE_PLAIN"))):
        for name in names:
            m.setattr(mod, name, _never(getattr(mod, name)))


def _outcome(path):
    """Everything a read gives, comparable with ==; an InputError as its message."""
    try:
        r = read_program(path)
    except InputError as exc:
        return ("error", str(exc))
    arrays = {k: (v.dtype.str, np.nan_to_num(np.asarray(v), nan=-7.0, posinf=7e9,
                                             neginf=-7e9).tolist())
              for k, v in vars(r).items() if isinstance(v, (np.ndarray, RowArray))}
    return (arrays, r.name, r.uframe, r.utool, r.tool_name, r.wobj_name,
            [str(f) for f in r.files], r.warnings)


def _fast_and_general(monkeypatch, path):
    """The outcome with the fast paths and with the line readers only: the same."""
    outcomes = []
    for general in (False, True):
        with monkeypatch.context() as m:
            if general:
                _general_only(m)
            outcomes.append(_outcome(path))
    assert outcomes[0] == outcomes[1], path.name
    return outcomes[0]


def _cartesian_spec(n, rng, **kw):
    J = rng.uniform(-170, 170, (n, 6))
    T = np.zeros((n, 4, 4))
    T[:, :3, :3] = xyzwpr_to_matrix(np.c_[np.zeros((n, 3)), rng.uniform(-3, 3, (n, 3))])[:, :3, :3]
    T[:, :3, 3], T[:, 3, 3] = rng.uniform(-900, 900, (n, 3)), 1.0
    branch = rng.integers(0, 4, n) * 2 + (J[:, 4] < 0)
    rapid = np.zeros(n, bool)
    rapid[n // 2] = True
    spec = dict(name="fast", positions="cartesian", user_T_tcp=T, branch=branch, rapid=rapid,
                speed_mm_s=np.where(np.arange(n) < n // 3, 20.0, 27.5),
                base_T_user=xyzwpr_to_matrix([1200, 10, 365, 0.01, -0.02, 0.3]),
                flange_T_tcp=xyzwpr_to_matrix([0, 0, 250, 0, -np.pi / 4, 0]))
    spec.update(kw)
    return J, ProgramSpec(**spec)


def _write(fmt, tmp_path, name, positions="cartesian", n=12, **kw):
    rng = np.random.default_rng(7)
    if positions == "cartesian":
        J, spec = _cartesian_spec(n, rng, **kw)
    else:
        J, spec = rng.uniform(-170, 170, (n, 6)), ProgramSpec(name="fast", **kw)
    return write_program(fmt, J, spec, tmp_path / name)


def _variants(written, edits: dict) -> dict[str, dict[Path, str]]:
    """Edited copies: ``edits`` name -> function(texts {file name: text}) -> texts."""
    texts = {p.name: p.read_text() for p in written.paths}
    return {name: fn(dict(texts)) for name, fn in edits.items()}


def _run_variants(monkeypatch, tmp_path, written, edits, main):
    out = {}
    for name, texts in _variants(written, edits).items():
        folder = tmp_path / "v" / name
        folder.mkdir(parents=True)
        for f, text in texts.items():
            (folder / f).write_bytes(text.encode("latin-1"))
        out[name] = _fast_and_general(monkeypatch, folder / main)
    return out


def _sub(file, old, new, count=1):
    def fn(texts):
        assert old in texts[file], (file, old)
        texts[file] = texts[file].replace(old, new, count)
        return texts
    return fn


def _line_edit(file, match, fn_line):
    """Apply ``fn_line`` to the first line of ``file`` containing ``match``."""
    def fn(texts):
        lines = texts[file].split("\n")
        i = next(k for k, ln in enumerate(lines) if match in ln)
        lines[i:i + 1] = fn_line(lines[i])
        texts[file] = "\n".join(lines)
        return texts
    return fn


# ------------------------------------------------------------------------------------- KRL

def _krl_edits():
    dat, src = "fast.dat", "fast.src"
    return {
        "plain": lambda t: t,
        "x_1e400": _line_edit(dat, "XP1=", lambda ln: [re.sub(r"X -?[\d.]+", "X 1e400", ln)]),
        "x_big": _line_edit(dat, "XP3=", lambda ln: [re.sub(r"X -?[\d.]+", "X 123456.0", ln)]),
        "x_nan": _line_edit(dat, "XP2=", lambda ln: [re.sub(r"Y -?[\d.]+", "Y nan", ln)]),
        "c_missing": _line_edit(dat, "XP4=", lambda ln: [re.sub(r",C -?[\d.]+", "", ln)]),
        "s_99": _line_edit(dat, "XP5=", lambda ln: [re.sub(r",S \d+", ",S 99", ln)]),
        "s_bits": _line_edit(dat, "XP5=", lambda ln: [re.sub(r",S \d+", ",S 10", ln)]),
        "s_binary": _line_edit(dat, "XP6=", lambda ln: [re.sub(r",S \d+", ",S 'B010'", ln)]),
        "spaced_decl": _line_edit(dat, "XP7=", lambda ln: [ln.replace(",", ", ")]),
        "twice": _line_edit(dat, "XP8=", lambda ln: [ln, ln.replace("XP8", "XP2")]),
        "undeclared": _sub(src, "LIN XP9", "LIN XP99"),
        "lower_case": _sub(src, "LIN XP9", "lin xp9"),
        "comment_blank": _line_edit(src, "LIN XP3", lambda ln: ["; a note", "", ln + " ; here"]),
        "cp_1e400": _sub(src, "$VEL.CP = ", "$VEL.CP = 1e400\n$VEL.CP = "),
        "cp_too_fast": _sub(src, "$VEL.CP = ", "$VEL.CP = 200\n$VEL.CP = "),
        "ptp_150": _sub(src, "BAS(#VEL_PTP,", "BAS(#VEL_PTP,150)\nBAS(#VEL_PTP,"),
        "base_changes": _line_edit(src, "LIN XP4", lambda ln: ["$BASE = BASE_DATA[3]", ln]),
        "home": _line_edit(src, "LIN XP4", lambda ln: ["PTP XHOME", "PTP $POS_ACT", ln]),
        "control": _line_edit(src, "LIN XP4", lambda ln: ["IF TRUE THEN", ln, "ENDIF"]),
        "truncated_dat": lambda t: {**t, dat: t[dat][:t[dat].index("XP10=") + 20]},
        "truncated_src": lambda t: {**t, src: t[src][:t[src].index("LIN XP10")]},
        "outside_def": lambda t: {**t, src: t[src].replace("END\n", "END\nLIN XP2\n")},
    }


@pytest.mark.parametrize("positions", ["cartesian", "joint"])
def test_krl_fast_path_agrees_on_edited_programs(monkeypatch, tmp_path, positions):
    w = _write("kuka-krl", tmp_path, "w", positions)
    edits = _krl_edits()
    if positions == "joint":
        edits = {
            "plain": lambda t: t,
            "a1_1e400": _line_edit("fast.dat", "XP3=", lambda ln: [
                re.sub(r"A1 -?[\d.]+", "A1 1e400", ln)]),
            "a6_missing": _line_edit("fast.dat", "XP4=", lambda ln: [
                re.sub(r",A6 -?[\d.]+", "", ln)]),
            "cartesian_among": _line_edit("fast.dat", "XP5=", lambda ln: [
                "DECL E6POS XP5={X 1.0000,Y 2.0000,Z 3.0000,A 4.00000,B 5.00000,C 6.00000,S 2,"
                "T 2,E1 0.0,E2 0.0,E3 0.0,E4 0.0,E5 0.0,E6 0.0}"]),
            "truncated": lambda t: {**t, "fast.dat": t["fast.dat"][:-40]},
        }
    got = _run_variants(monkeypatch, tmp_path, w, edits, "fast.src")
    errors = {k for k, v in got.items() if v[0] == "error"}
    if positions == "joint":
        assert errors == {"a1_1e400", "a6_missing", "truncated"}
        assert "XP3" in got["a1_1e400"][1] or "point 3" in got["a1_1e400"][1]
        assert got["cartesian_among"][0]["cartesian"][1].count(True) == 1
        return
    assert errors == {"x_1e400", "x_big", "x_nan", "c_missing", "s_99", "undeclared",
                      "cp_1e400", "cp_too_fast", "ptp_150", "base_changes", "truncated_dat",
                      "outside_def"}   # truncated_src: a .src without END is read to its end
    # errors name the file and line where the bad value stands
    assert "fast.dat:6" in got["x_big"][1] and "fast.dat:5" in got["x_nan"][1]
    assert "fast.dat" in got["x_1e400"][1] and "fast.src" in got["cp_1e400"][1]
    warned = {k: "\n".join(v[-1]) for k, v in got.items() if k not in errors}
    assert "S 10 has bits above bit 2" in warned["s_bits"]
    assert "XHOME is KUKA's global home" in warned["home"]
    assert "control flow" in warned["control"]
    assert got["twice"][0]["user_T_tcp"] != got["plain"][0]["user_T_tcp"]
    assert got["lower_case"][0]["user_T_tcp"] == got["plain"][0]["user_T_tcp"]


@pytest.mark.parametrize("positions", ["cartesian", "joint"])
def test_krl_fast_path_agrees_on_split_programs(monkeypatch, tmp_path, positions):
    w = _write("kuka-krl", tmp_path, "split", positions, n=60, max_lines=30)
    assert len(w.paths) > 4
    got = _fast_and_general(monkeypatch, w.paths[0])
    assert got[0] != "error" and len(got[0]["source_line"][1]) == 60
    # the sub-modules are the fast path's: every motion line and declaration in bulk
    src, dat = w.paths[2], w.paths[3]
    plain = kuka_krl._SrcLines(read_text(src))
    motions = [n for n, k in zip(plain.names, plain.kind) if k <= 1]
    assert len(motions) == src.read_text().count(" XP") > 5
    assert (kuka_krl._Decls(dat).rows(motions) >= 0).all()


def test_krl_fast_path_agrees_on_other_tools_files(monkeypatch):
    for path in sorted((DATA / "krl").glob("*.src")):
        _fast_and_general(monkeypatch, path)


# ------------------------------------------------------------------------------------ RAPID

def _rapid_edits():
    mod = "fast.mod"
    return {
        "plain": lambda t: t,
        "x_1e400": _line_edit(mod, "robtarget p3:=", lambda ln: [
            re.sub(r"\[\[-?[\d.]+", "[[1e400", ln)]),
        "x_nan": _line_edit(mod, "robtarget p3:=", lambda ln: [
            re.sub(r"\[\[-?[\d.]+", "[[nan", ln)]),
        "not_unit": _line_edit(mod, "robtarget p4:=", lambda ln: [
            re.sub(r"\],\[-?[\d.]+,", "],[0.5,", ln, count=1)]),
        "cfx_9": _line_edit(mod, "robtarget p5:=", lambda ln: [
            re.sub(r",(-?\d+)\],\[9E", ",9],[9E", ln)]),
        "missing_field": _line_edit(mod, "robtarget p6:=", lambda ln: [
            re.sub(r",\[-?\d+,-?\d+,-?\d+,-?\d+\]", "", ln)]),
        "spaced": _line_edit(mod, "robtarget p7:=", lambda ln: [ln.replace(",", ", ")]),
        "twice": _line_edit(mod, "robtarget p8:=", lambda ln: [ln, ln.replace("p8", "p2")]),
        "undeclared": _sub(mod, "MoveL p9,", "MoveL p99,"),
        "speed_typo": _sub(mod, "MoveL p9, vofp2", "MoveL p9, vofp999"),
        "predefined": _sub(mod, "MoveL p9, vofp2", "MoveL p9, v100"),
        "fine": _sub(mod, "MoveL p9, vofp2, z1", "MoveL p9, vofp2, fine"),
        "tool_changes": _sub(mod, "MoveL p9, vofp2, z1, fast_tool", "MoveL p9, vofp2, z1, tool0"),
        "multi_line": _line_edit(mod, "MoveL p4,", lambda ln: [ln.replace(", z1", ",\n z1")]),
        "comment": _line_edit(mod, "MoveL p4,", lambda ln: ["        ! note", ln + " ! here"]),
        "control": _line_edit(mod, "MoveL p4,", lambda ln: ["IF TRUE THEN", ln, "ENDIF"]),
        "open_statement": _line_edit(mod, "MoveL p4,", lambda ln: ["        WaitTime", ln]),
        "assigned": _line_edit(mod, "MoveL p4,", lambda ln: [
            "        p5 := [[1,2,3],[1,0,0,0],[0,0,0,0],[9E+09,9E+09,9E+09,9E+09,9E+09,9E+09]];",
            ln]),
        "truncated": lambda t: {**t, mod: t[mod][:t[mod].index("MoveL p10")]},
    }


def test_rapid_fast_path_agrees_on_edited_programs(monkeypatch, tmp_path):
    w = _write("abb-rapid", tmp_path, "w")
    got = _run_variants(monkeypatch, tmp_path, w, _rapid_edits(), "fast.mod")
    errors = {k for k, v in got.items() if v[0] == "error"}
    # open_statement: "WaitTime" without ";" takes the next line into its statement; truncated:
    # a module cut before ENDPROC is read to its end (both as the line reader does)
    assert errors == {"x_1e400", "x_nan", "not_unit", "cfx_9", "missing_field", "undeclared",
                      "tool_changes"}
    assert len(got["open_statement"][0]["source_line"][1]) == 11
    assert "fast.mod:" in got["x_1e400"][1] and "fast.mod:" in got["undeclared"][1]
    warned = {k: "\n".join(v[-1]) for k, v in got.items() if k not in errors}
    assert "vofp999 is neither declared" in warned["speed_typo"]
    assert got["predefined"][0]["speed"][1][8] == 100.0
    assert got["fine"][0]["fine"][1][8] is True
    assert got["multi_line"][0]["user_T_tcp"] == got["plain"][0]["user_T_tcp"]
    assert got["twice"][0]["user_T_tcp"] != got["plain"][0]["user_T_tcp"]


def test_rapid_fast_path_agrees_on_split_programs_and_other_tools(monkeypatch, tmp_path):
    w = _write("abb-rapid", tmp_path, "split", n=60, max_lines=40)
    assert len(w.paths) > 3
    got = _fast_and_general(monkeypatch, w.paths[0])
    assert got[0] != "error" and len(got[0]["source_line"][1]) == 60
    sub = abb_rapid._Module(w.paths[1])        # a sub-module: its moves are one plain run
    assert [body for body in sub.procs.values()][0][-1][0] is None
    assert len(sub.moves.rows) == w.paths[1].read_text().count("MoveL") \
        + w.paths[1].read_text().count("MoveJ") > 5
    w = _write("abb-rapid", tmp_path, "joint", positions="joint")
    _fast_and_general(monkeypatch, w.paths[0])
    for path in sorted((DATA / "rapid").glob("*.mod")):
        _fast_and_general(monkeypatch, path)


def test_rapid_fast_module_keeps_no_text_and_refuses_a_changed_file(tmp_path):
    """A module read by the fast path keeps arrays, not its lines: a declaration or a move the
    line reader needs later is read from the file again, and a file changed since its parse is
    refused naming it."""
    w = _write("abb-rapid", tmp_path, "split", n=60, max_lines=40)
    sub = abb_rapid._Module(w.paths[1])
    assert sub.moves._lines._lines is None and sub.data._lines is sub.moves._lines
    lines = w.paths[1].read_text().splitlines()
    line, stmt = sub.moves.statement(0)
    assert stmt == lines[line - 1].strip().rstrip(";")
    typ, value, dline = sub.data["P1"]
    assert typ == "robtarget" and dline == 1 + next(i for i, t in enumerate(lines)
                                                     if " p1:=" in t)
    assert value == lines[dline - 1].split(":=", 1)[1].rstrip(";")
    assert "P1" in sub.data and "P999" not in sub.data and sub.data.get("P999") is None
    again = abb_rapid._Module(w.paths[1])
    w.paths[1].write_text(w.paths[1].read_text() + "! edited\n")
    with pytest.raises(InputError, match="changed while it was read") as e:
        again.moves.statement(0)
    assert w.paths[1].name in str(e.value)


def test_line_records_finds_whole_lines():
    pat = re.compile(r"^[ \t]*LIN (\w+)( C_DIS)?$", re.M)
    lines = ["DEF x( )", "LIN A C_DIS", "  LIN B", "LIN C C_DIS ; no", "", "LIN D"]
    rec = LineRecords(pat, lines)
    assert rec.index.tolist() == [1, 2, 5] and rec.others == [0, 3, 4]
    assert rec.groups == [["A", "B", "D"], [" C_DIS", None, None]]
    sub = LineRecords(pat, lines, [0, 2, 3])
    assert sub.index.tolist() == [2] and sub.others == [0, 3]
    empty = LineRecords(pat, [])
    assert len(empty) == 0 and empty.others == []


# ------------------------------------------------------------------------- chunked read-back

@pytest.mark.parametrize("fmt,suffix", [("kuka-krl", ".src"), ("abb-rapid", ".mod")])
def test_cartesian_proof_in_chunks_is_the_whole_proof(monkeypatch, tmp_path, fmt, suffix):
    """The controller's IK of the poses read back (``ik_config``: the written branch first, the
    turns and the unwrap carried across chunks) and the proof, in 7-point chunks: the same bits
    as in one piece."""
    import ofpcomp.base._chunks as chunking
    from ofpcomp.compensation import (compensate_path, load_cell, program_spec,
                                      readback_figures, write_checked_program)
    from ofpcomp.demo import edge_strip
    from ofpcomp.measurements import paper_truth
    from ofpcomp.model import Geometry, ik_config, load_robot

    cell = load_cell()
    robot = load_robot(cell.robot)
    job = compensate_path(robot, edge_strip(40), cell, Geometry(paper_truth().dh))
    got = []
    for size in (10**9, 7):
        monkeypatch.setattr(chunking, "CHUNK_POINTS", size)
        cp = write_checked_program(job, fmt, tmp_path / str(size) / f"BIG{suffix}",
                                   spec=program_spec(job, name="big"), allow=True,
                                   any_brand=True)
        p = cp.proof
        got.append((readback_figures(cp), p.joints_deg.tobytes(), p.speed_ratio.tobytes(),
                    p.path.vector.tobytes(), p.path.angle_deg.tobytes(),
                    cp.rounding_float32.norm.tobytes()))
        # the IK alone, with branches to keep (-1) and windows, from a start position
        T = Chain(robot).fk(job.compensation.q)
        b = branch_index(robot, job.compensation.q)
        b[[3, 7, 8, 20]] = -1
        J = job.controller_joints_deg
        W = np.full((len(J), 6, 2), np.nan)
        turn = 360.0 if J[4, 5] < 0 else -360.0   # point 5 pinned one turn over: the free
        W[4, 5] = J[4, 5] + turn - 5.0, J[4, 5] + turn + 5.0   # points after follow that turn
        r = ik_config(robot, T, b, W, start_deg=J[0])
        assert np.abs(r.joints_deg[4:, 5] - J[4:, 5] - turn).max() < 1e-6
        got[-1] += (r.joints_deg.tobytes(), r.status.tolist(), r.branch.tolist())
    assert got[0] == got[1]
    assert got[0][0]["positions"] == "cartesian"


def test_ik_config_unwrap_in_chunks_is_numpys_unwrap():
    from ofpcomp.model._ik_config import _Unwrap

    rng = np.random.default_rng(4)
    for trial in range(60):
        n = int(rng.integers(1, 40))
        p = (np.cumsum(rng.normal(0, 2.5, (n, 6)), axis=0) + np.pi) % (2 * np.pi) - np.pi
        p[rng.random((n, 6)) < 0.1] = np.pi          # steps of exactly half a turn
        p[rng.random((n, 6)) < 0.1] = -0.0
        want = np.unwrap(p, axis=0)
        for size in (1, 2, 7, 100):
            u = _Unwrap()
            got = np.concatenate([u(p[s:s + size]) for s in range(0, n, size)])
            assert got.tobytes() == want.tobytes(), (trial, size)
