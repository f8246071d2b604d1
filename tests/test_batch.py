"""Batch compensation: rows per input, bad files, byte-identical output for any --jobs, resume,
safe names, worker crashes, the command line."""

import csv
import dataclasses
import json
import multiprocessing
import os
import re
from pathlib import Path

import numpy as np
import pytest

from conftest import random_geometry
from ofpcomp.paths import _toolpath as toolpath
from ofpcomp.batch import MANIFEST, assign_names, expand_inputs, run_batch
from ofpcomp.compensation import load_cell
from ofpcomp.base import InputError
from ofpcomp.model import fk
from ofpcomp.model import Geometry
from ofpcomp.compensation import compensate_path, program_spec, write_checked_program
from ofpcomp.post import read_program
from ofpcomp.post import NAME_PATTERNS
from ofpcomp.paths import ToolPath

#: the bundled cell with the tool rotation its search finds for these paths, fixed (fast)
CELL = dataclasses.replace(load_cell(), rotation_search=False, tool_rotation_deg=60.0)
GEOMETRY = random_geometry(np.random.default_rng(7), frames=False)


def edge_path(n=80, shift=0.0, name="LE"):
    """A leading-edge-like strip, reachable in the bundled cell."""
    s = np.linspace(0.0, 1.0, n)
    P = np.column_stack([-25 + 4 * np.sin(5 * s) + shift, 2 * np.cos(3 * s), 10 + 160 * s])
    a = np.column_stack([-np.ones(n), 0.3 * np.sin(4 * s), 0.1 * np.cos(2 * s)])
    return ToolPath(P, a, name=name)


def write_csv(path: Path, tp: ToolPath) -> Path:
    rows = np.column_stack([tp.positions, tp.axes])
    path.write_text("x,y,z,i,j,k\n" + "".join(",".join(f"{v:.6f}" for v in r) + "\n" for r in rows))
    return path


def mixed_folder(folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    toolpath.write(edge_path(60, name="BLADE 1"), folder / "a_good.apt")
    write_csv(folder / "b_good.csv", edge_path(90, shift=3.0))
    (folder / "c_garbage.apt").write_text("PARTNO/JUNK\nGOTO/1.0,2.0,abc\nFINI\n")
    far = edge_path(70)
    far.positions[30] += (3000.0, 0.0, 0.0)
    write_csv(folder / "d_unreachable.csv", far)
    (folder / "notes.txt").write_text("not a tool path\n")
    return folder


def tree_bytes(root: Path) -> dict:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file()}


@pytest.fixture(scope="module")
def mixed(tmp_path_factory):
    base = tmp_path_factory.mktemp("mixed")
    folder = mixed_folder(base / "cam")
    results = {jobs: run_batch([folder], GEOMETRY, base / f"out{jobs}", "fanuc-ls", jobs=jobs,
                               cell=CELL) for jobs in (1, 2)}
    return folder, base, results


def test_mixed_folder_rows_programs_and_summary(mixed, robot):
    folder, base, results = mixed
    res = results[1]
    out = base / "out1"
    assert [r.file.rsplit("/", 1)[-1] for r in res.rows] == [
        "a_good.apt", "b_good.csv", "c_garbage.apt", "d_unreachable.csv"]  # notes.txt ignored
    assert [r.status for r in res.rows] == ["ok", "ok", "failed", "refused"]
    assert [r.program for r in res.rows] == ["A_GOOD", "B_GOOD", "C_GARBAGE", "D_UNREACHABLE"]
    assert res.failed == res.rows[2:]
    good, bad, far = res.rows[0], res.rows[2], res.rows[3]
    assert re.search(r"c_garbage\.apt:2: .*GOTO", bad.error) and bad.points is None
    assert "unreachable" in far.error and "31" in far.error and far.outputs == []
    assert far.before is not None and far.points == 70  # compensated, but not written
    # the programs: what compensate writes for the same input, byte for byte
    for row, src in zip(res.rows[:2], ("a_good.apt", "b_good.csv")):
        assert row.outputs == [f"{row.program}.LS"]
        job = compensate_path(robot, toolpath.read(folder / src), CELL, GEOMETRY)
        cp = write_checked_program(job, "fanuc-ls", base / "direct",
                                   spec=program_spec(job, name=row.program))
        assert (out / row.outputs[0]).read_bytes() == cp.written.paths[0].read_bytes()
        assert row.points == len(job.path)
        assert row.after["max_mm"] < 1e-9 and 1e-5 < row.rounding["max_mm"] < 1e-3
        assert row.before["max_mm"] == pytest.approx(job.uncompensated.stats()["max_mm"], rel=1e-12)
    # the program read back, through the true geometry, is on the path
    back = read_program(out / good.outputs[0])
    q = robot.from_controller(np.deg2rad(back.joints_deg))
    T = fk(robot, q, Geometry(GEOMETRY.dh, tool=CELL.utool_geometry_rad))
    user = np.linalg.inv(CELL.base_T_user)[None] @ T
    np.testing.assert_allclose(user[:, :3, 3], toolpath.read(folder / "a_good.apt").positions,
                               atol=1e-3)
    # summaries: one row per input
    table = list(csv.DictReader((out / "summary.csv").open()))
    assert [t["status"] for t in table] == ["ok", "ok", "failed", "refused"]
    assert table[0]["outputs"] == "A_GOOD.LS" and table[0]["points"] == "60"
    assert float(table[0]["before_max_mm"]) == pytest.approx(good.before["max_mm"], rel=1e-5)
    assert table[2]["error"] == bad.error and table[2]["points"] == ""
    doc = json.loads((out / "summary.json").read_text())
    assert doc["counts"] == {"ok": 2, "refused": 1, "failed": 1}
    assert [r["status"] for r in doc["rows"]] == ["ok", "ok", "failed", "refused"]
    # per-input reports: also for the refused path (its issues, 1-based points), not for garbage
    rep = json.loads((out / "reports/D_UNREACHABLE/summary.json").read_text())
    assert rep["status"] == "refused" and rep["outputs"] == []
    assert any(i["kind"] == "unreachable" and 31 in i["points"] for i in rep["issues"])
    assert json.loads((out / good.report).read_text())["deviation"]["after"]["max_mm"] < 1e-9
    assert not (out / "reports/C_GARBAGE").exists()
    assert sorted(tree_bytes(out)) == sorted(
        [MANIFEST, "summary.csv", "summary.json", "A_GOOD.LS", "B_GOOD.LS"]
        + [f"reports/{n}/summary.json" for n in ("A_GOOD", "B_GOOD", "D_UNREACHABLE")])


def test_output_bytes_independent_of_jobs(mixed):
    _, base, _ = mixed
    one, two = tree_bytes(base / "out1"), tree_bytes(base / "out2")
    assert one == two and len(one) == 8


def test_resume_skips_up_to_date_and_redoes_changed(tmp_path):
    folder = mixed_folder(tmp_path / "cam")
    out = tmp_path / "out"
    first = run_batch([folder], GEOMETRY, out, "fanuc-ls", jobs=2, cell=CELL, resume=True)
    assert not first.reused
    before = tree_bytes(out)
    mtimes = {p: p.stat().st_mtime_ns for p in out.rglob("*.LS")}
    again = run_batch([folder], GEOMETRY, out, "fanuc-ls", jobs=2, cell=CELL, resume=True)
    assert [r.reused for r in again.rows] == [True, True, False, False]  # failures are redone
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*.LS")} == mtimes
    assert tree_bytes(out) == before
    # an input changes: only it is redone
    write_csv(folder / "b_good.csv", edge_path(90, shift=4.0))
    third = run_batch([folder], GEOMETRY, out, "fanuc-ls", jobs=2, cell=CELL, resume=True)
    assert [r.reused for r in third.rows] == [True, False, False, False]
    assert (out / "A_GOOD.LS").stat().st_mtime_ns == mtimes[out / "A_GOOD.LS"]
    assert (out / "B_GOOD.LS").read_bytes() != before["B_GOOD.LS"]
    # an output edited by hand, another calibration, other options: redone
    (out / "A_GOOD.LS").write_text("edited\n")
    fourth = run_batch([folder], GEOMETRY, out, "fanuc-ls", jobs=2, cell=CELL, resume=True)
    assert [r.reused for r in fourth.rows[:2]] == [False, True]
    assert (out / "A_GOOD.LS").read_bytes() == before["A_GOOD.LS"]
    other = Geometry(GEOMETRY.dh * 1.01)
    fifth = run_batch([folder], other, out, "fanuc-ls", jobs=2, cell=CELL, resume=True)
    assert not fifth.reused
    moved = CELL.with_frames(uframe=CELL.uframe_xyzwpr + [5.0, 0, 0, 0, 0, 0])
    assert not run_batch([folder], other, out, "fanuc-ls", jobs=1, cell=moved, resume=True).reused
    # an input that went bad: its old program is removed, not left to be run by mistake
    (folder / "a_good.apt").write_text("GOTO/1,2\n")
    sixth = run_batch([folder], other, out, "fanuc-ls", jobs=2, cell=moved, resume=True)
    assert sixth.rows[0].status == "failed"
    assert not (out / "A_GOOD.LS").exists() and not (out / "reports/A_GOOD").exists()
    assert (out / "B_GOOD.LS").exists()
    # without resume everything is done again, with the same bytes as a fresh folder
    fresh = tmp_path / "fresh"
    run_batch([folder], other, fresh, "fanuc-ls", jobs=1, cell=moved)
    run_batch([folder], other, out, "fanuc-ls", jobs=1, cell=moved)
    assert tree_bytes(fresh) == tree_bytes(out)


def test_names_follow_controller_rules_stay_inside_and_never_collide(tmp_path):
    cam = tmp_path / "cam"
    (cam / "sub").mkdir(parents=True)
    stems = ["my blade ü", "My_Blade_U", "MY-BLADE-U", "summary", "con", "..x", "x",
             "a" * 50 + "1", "a" * 50 + "2", "7th stage", "日本"]
    for k, stem in enumerate(stems):
        write_csv(cam / f"{stem}.csv", edge_path(50 + k))
    write_csv(cam / "sub" / "x.csv", edge_path(40))
    outside = tmp_path / "outside.txt"
    outside.write_text("keep me\n")
    for fmt, suffix in (("fanuc-ls", ".LS"), ("csv", ".csv")):
        out = tmp_path / f"out-{fmt}"
        out.mkdir()
        (out / f"X{suffix}" if fmt == "fanuc-ls" else out / "x.csv").symlink_to(outside)
        res = run_batch([cam, f"{cam}/sub/../sub/*.csv", cam / "x.csv"], GEOMETRY, out, fmt,
                        jobs=2, cell=CELL)
        assert len(res.rows) == len(stems) + 1  # "x.csv" given three ways counts once
        names = [r.program for r in res.rows]
        assert len({n.upper() for n in names}) == len(names)
        assert all(NAME_PATTERNS[fmt].fullmatch(n) for n in names)
        assert "SUMMARY" not in {n.upper() for n in names}
        by_file = {Path(r.file).resolve().relative_to(cam.resolve()).as_posix(): r
                   for r in res.rows}
        assert [by_file[f].program.upper() for f in ("..x.csv", "sub/x.csv", "x.csv")] == [
            "X", "X_2", "X_3"]
        # the name that resolves outside (a planted symlink) is refused, nothing leaves DIR
        x = by_file["..x.csv"]
        assert x.status == "failed" and "leave" in x.error and x.outputs == []
        assert outside.read_text() == "keep me\n"
        ok = [r for r in res.rows if r.status == "ok"]
        assert len(ok) == len(res.rows) - 1
        files = [o for r in ok for o in r.outputs]
        assert len({f.lower() for f in files}) == len(files) == len(ok)
        for r in ok:
            assert (out / r.outputs[0]).resolve().parent == out.resolve()
            back = read_program(out / r.outputs[0])
            assert back.name == r.program and len(back.joints_deg) == r.points
        if fmt == "fanuc-ls":
            assert by_file["con.csv"].program == "CON_P"
            assert by_file["7th stage.csv"].program == "P7TH_STAGE"
            assert by_file["日本.csv"].program == "PROGRAM"
            same = ("MY-BLADE-U", "My_Blade_U", "my blade ü")
            assert [by_file[f"{s}.csv"].program for s in same] == [
                "MY_BLADE_U", "MY_BLADE_U_2", "MY_BLADE_U_3"]
            longs = [by_file[f"{'a' * 50}{d}.csv"].program for d in "12"]
            assert longs == ["A" * 36, "A" * 34 + "_2"]
        else:  # case kept, collisions still judged without regard to case
            assert {by_file[f"{s}.csv"].program for s in ("MY-BLADE-U", "My_Blade_U",
                                                          "my blade ü")} == {
                "MY_BLADE_U", "My_Blade_U_2", "my_blade_u_3"}
        assert not [p for p in out.rglob("*") if p.name.startswith(".ofpcomp-stage")
                    or p.suffix == ".tmp"]


def test_sub_programs_never_overwrite_another_inputs_program(tmp_path):
    cam = tmp_path / "cam"
    cam.mkdir()
    write_csv(cam / "a.csv", edge_path(120))  # split into a_001, a_002 ... by max_lines
    write_csv(cam / "a_001.csv", edge_path(40, shift=2.0))
    outs = {}
    for jobs in (1, 2):
        res = run_batch([cam], GEOMETRY, tmp_path / f"o{jobs}", "kuka-krl", jobs=jobs, cell=CELL,
                        max_lines=60, any_brand=True)  # the post's split, on the FANUC arm
        outs[jobs] = tree_bytes(tmp_path / f"o{jobs}")
        a, b = res.rows
        assert a.program == "a" and "a_001.src" in a.outputs
        assert b.status == "ok" and b.program == "a_001_2" and b.outputs[0] == "a_001_2.src"
        assert not set(a.outputs) & set(b.outputs)
        o = tmp_path / f"o{jobs}"
        assert len(read_program(o / "a.src").joints_deg) == 120
        assert len(read_program(o / b.outputs[0]).joints_deg) == 40
    assert outs[1] == outs[2]


def _crash(path, **_):
    os._exit(3)


@pytest.mark.skipif(multiprocessing.get_start_method() != "fork",
                    reason="the test's reader reaches the workers through fork")
def test_worker_crash_costs_only_its_input(tmp_path, monkeypatch):
    monkeypatch.setitem(toolpath._READERS, ".boom", _crash)
    cam = tmp_path / "cam"
    cam.mkdir()
    for k in range(3):
        write_csv(cam / f"p{k}.csv", edge_path(40 + k))
    (cam / "p1x.boom").write_text("x\n")
    res = run_batch([cam, cam / "p1x.boom"], GEOMETRY, tmp_path / "out", "csv", jobs=2,
                    cell=CELL)
    assert [r.status for r in res.rows] == ["ok", "ok", "failed", "ok"]
    assert "worker process died" in res.rows[2].error


def test_expand_inputs(tmp_path):
    cam = mixed_folder(tmp_path / "cam")
    (cam / "deep").mkdir()
    write_csv(cam / "deep" / "z.csv", edge_path(10))
    (cam / "out").mkdir()
    write_csv(cam / "out" / "old.csv", edge_path(10))
    files, warnings = expand_inputs([cam, f"{cam}/**/*.csv", cam / "missing.apt", "nomatch*.cls"],
                                    exclude=cam / "out")
    names = [f.relative_to(cam.resolve()).as_posix() for f in files]
    assert names == ["a_good.apt", "b_good.csv", "c_garbage.apt", "d_unreachable.csv",
                     "deep/z.csv", "missing.apt"]
    assert len(warnings) == 1 and "nomatch" in warnings[0]
    assert assign_names([Path("a/b.apt"), Path("c/B.csv"), Path("b_2.apt")], "fanuc-ls") == [
        "B", "B_2", "B_2_2"]


def test_bad_usage_raises(tmp_path):
    cam = mixed_folder(tmp_path / "cam")
    with pytest.raises(InputError, match="no tool path files"):
        run_batch([tmp_path / "empty*.apt"], GEOMETRY, tmp_path / "o", cell=CELL)
    with pytest.raises(InputError, match="calibration file not found"):
        run_batch([cam], tmp_path / "nope.json", tmp_path / "o", cell=CELL)
    with pytest.raises(InputError, match="jobs"):
        run_batch([cam], GEOMETRY, tmp_path / "o", jobs=0, cell=CELL)
    with pytest.raises(InputError, match="format"):
        run_batch([cam], GEOMETRY, tmp_path / "o", fmt="gcode", cell=CELL)
    (tmp_path / "file").write_text("")
    with pytest.raises(InputError, match="is a file"):
        run_batch([cam], GEOMETRY, tmp_path / "file", cell=CELL)
    assert not (tmp_path / "o").exists()


def _cli(argv, capsys):
    from ofpcomp.cli import _app as cli

    with pytest.raises(SystemExit) as exc:
        cli.main(argv)
    cap = capsys.readouterr()
    return exc.value.code, cap.out, cap.err


def test_cli_usage_errors_exit_2(tmp_path, capsys):
    cam = mixed_folder(tmp_path / "cam")
    code, _, err = _cli(["batch", str(cam), "--calibration", str(tmp_path / "nope.json"),
                         "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and "nope.json: calibration file not found" in err
    assert len(err.strip().splitlines()) == 1
    (tmp_path / "cal.json").write_text("{}")
    code, _, err = _cli(["batch", str(tmp_path / "x*.apt"), "--calibration",
                         str(tmp_path / "cal.json"), "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and "no tool path files" in err


def _calibration_file(tmp_path, capsys):
    """``ofpcomp simulate``'s truth.json when that command exists, else GEOMETRY saved."""
    cal = pytest.importorskip("ofpcomp.calibration._file")
    try:
        import ofpcomp.cli.commands.simulate  # noqa: F401
    except ImportError:
        path = tmp_path / "truth.json"
        cal.Calibration("fanuc_m710ic50", GEOMETRY.dh, method="truth").save(path)
        return path
    code, _, err = _cli(["simulate", str(tmp_path / "sim"), "--seed", "3"], capsys)
    assert code == 0, err
    return tmp_path / "sim" / "truth.json"


def _run(argv):
    """The command through typer itself (exit codes from typer.Exit), output captured."""
    from typer.testing import CliRunner

    from ofpcomp.cli import _app as cli

    res = CliRunner().invoke(cli.app, argv)
    return res.exit_code, res.stdout


def test_cli_with_a_calibration_file(tmp_path, capsys):
    truth = _calibration_file(tmp_path, capsys)
    cam = mixed_folder(tmp_path / "cam")
    cell = tmp_path / "cell.toml"
    cell.write_text(Path(__file__).resolve().parents[1].joinpath(
        "ofpcomp", "cells", "default.toml").read_text().replace(
        "rotation_search = true", "rotation_search = false").replace(
        "tool_rotation_deg = 0.0", "tool_rotation_deg = 60.0"))
    argv = ["batch", str(cam), "--calibration", str(truth), "--out", str(tmp_path / "o"), "-q",
            "--cell", str(cell), "--utool", "0,0,250,0,-45,0", "--format", "abb-rapid",
            "--any-brand"]  # the FANUC arm in a RAPID program: allowed explicitly
    code, out = _run(argv)
    assert code == 1, out
    assert re.search(r"^failed +.*c_garbage\.apt:2", out, re.M)
    assert "4 files: 2 ok, 1 refused, 1 failed (0 up to date)" in out
    table = list(csv.DictReader((tmp_path / "o" / "summary.csv").open()))
    assert [t["status"] for t in table] == ["ok", "ok", "failed", "refused"]
    assert table[0]["outputs"] == "a_good.mod"
    assert float(table[0]["before_max_mm"]) > 0.1 and float(table[0]["after_max_mm"]) < 1e-6
    code, out = _run(argv + ["--resume", "--jobs", "1"])
    assert code == 1 and "(2 up to date)" in out
    code, out = _run(argv + ["--resume", "--utool", "0,0,251,0,-45,0"])  # other options: redone
    assert code == 1 and "(0 up to date)" in out
    # all good: exit 0; a calibration of another robot: exit 2 with one line on stderr
    argv[1] = str(cam / "a_good.apt")
    assert _run(argv)[0] == 0
    doc = json.loads(truth.read_text())
    doc["robot"] = "some_other_robot"
    (tmp_path / "other.json").write_text(json.dumps(doc))
    argv[3] = str(tmp_path / "other.json")
    code, _, err = _cli(argv, capsys)
    assert code == 2 and "some_other_robot" in err and len(err.strip().splitlines()) == 1


def test_console_script_exits_1_when_a_file_failed(tmp_path, capsys):
    truth = _calibration_file(tmp_path, capsys)
    cam = mixed_folder(tmp_path / "cam")
    code, _, _ = _cli(["batch", str(cam / "c_garbage.apt"), "--calibration", str(truth),
                       "--out", str(tmp_path / "o"), "-q"], capsys)
    assert code == 1


def test_figures_give_the_full_report_per_input(tmp_path):
    pytest.importorskip("ofpcomp.reports._compensation")
    cam = mixed_folder(tmp_path / "cam")
    out = tmp_path / "out"
    res = run_batch([cam / "a_good.apt"], GEOMETRY, out, "csv", jobs=1, cell=CELL, figures=True)
    assert [r.status for r in res.rows] == ["ok"]
    for r in res.rows:
        doc = json.loads((out / r.report).read_text())
        assert "report.html" in doc["figures"] and len(doc["figures"]) >= 3
        for name in doc["figures"]:
            assert (out / r.report).with_name(name).stat().st_size > 1000
        html = (out / r.report).with_name("report.html").read_text()
        assert ".ofpcomp-stage" not in html and str(tmp_path) not in html
    assert "a_good.csv" in (out / "reports/a_good/report.html").read_text()


def test_input_summary_bounds_its_point_lists(tmp_path):
    """A long input's issue lists the first LISTED_POINTS points (1-based), its count, whether
    all, and the complete list as runs in points.csv beside the summary (moved with it)."""
    from ofpcomp.reports import LISTED_POINTS, POINT_LISTS

    n, first_far = LISTED_POINTS + 200, 100   # 1100 unreachable points: a list cut
    far = edge_path(n)
    far.positions[first_far:] += (3000.0, 0.0, 0.0)
    src = write_csv(tmp_path / "long.csv", far)
    res = run_batch([src], GEOMETRY, tmp_path / "out", "fanuc-ls", jobs=1, cell=CELL)
    assert [r.status for r in res.rows] == ["refused"]
    folder = tmp_path / "out" / "reports" / res.rows[0].program
    rep = json.loads((folder / "summary.json").read_text())
    j, issue = next((j, i) for j, i in enumerate(rep["issues"]) if i["kind"] == "unreachable")
    assert issue["count"] == n - first_far and not issue["points_complete"]
    assert issue["points"] == list(range(first_far + 1, first_far + 1 + LISTED_POINTS))
    assert rep["point_lists"] == POINT_LISTS
    rows = (folder / POINT_LISTS).read_text().splitlines()
    assert rows[0] == "list,first,last" and f"issues[{j}].points,{first_far + 1},{n}" in rows
    short = [i for i in rep["issues"] if i["count"] <= LISTED_POINTS]
    assert all(i["points_complete"] and len(i["points"]) == i["count"] for i in short)
