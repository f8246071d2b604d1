"""Reports: headless figures, summary.json against an independent recomputation, HTML."""

import json

import numpy as np
import pytest
import trimesh
from matplotlib.image import imread

from ofpcomp.reports import _compensation as report
from ofpcomp.compensation import load_cell
from ofpcomp.compensation import check_program
from ofpcomp.demo import edge_strip
from ofpcomp.compensation import deviation
from ofpcomp.model import fk
from ofpcomp.measurements import paper_truth
from ofpcomp.model import Geometry
from ofpcomp.compensation import compensate_path, program_spec, write_checked_program
from ofpcomp.post import read_program
from ofpcomp.base import invert

TABLE2 = paper_truth().dh


def leading_edge_path(n=120):
    return edge_strip(n, name="LE <TEST> & co")


@pytest.fixture(scope="module")
def written(robot, tmp_path_factory):
    """One compensation with a program and a full report (with a mesh figure)."""
    tmp = tmp_path_factory.mktemp("rep")
    cell, path = load_cell(), leading_edge_path()
    job = compensate_path(robot, path, cell, Geometry(TABLE2))
    cp = write_checked_program(job, "fanuc-ls", tmp / "le.ls", spec=program_spec(job, name="le"))
    cal = tmp / "cal.json"
    cal.write_text('{"stand-in": "any file: its hash is recorded"}\n')
    mesh = trimesh.creation.box(extents=(60.0, 40.0, 180.0))
    mesh.apply_translation((-10.0, 0.0, 90.0))
    files = report.write_compensation_report(tmp / "report", job, cp, tolerance_mm=0.05,
                                             calibration=cal, mesh=mesh)
    return job, cp, cal, files


def _png_ok(path, min_kb=15):
    img = imread(path)
    assert img.ndim == 3 and img.shape[0] > 300 and img.shape[1] > 300
    assert path.stat().st_size > min_kb * 1024
    assert img[..., :3].std() > 0.02  # not a blank canvas


def test_figures_are_written_headless(written):
    *_, files = written
    names = sorted(p.name for p in files.figures)
    assert names == ["deviation_along_path.png", "deviation_histograms.png",
                     "deviation_on_mesh.png", "paths_3d.png"]
    for p in files.figures:
        _png_ok(p)


def test_summary_agrees_with_independent_recomputation(robot, written):
    job, cp, cal, files = written
    s = json.loads(files.summary.read_text())
    cell, path = job.cell, job.path
    g = Geometry(TABLE2, tool=cell.utool_geometry_rad)
    user_T_base = invert(cell.base_T_user)

    def norms(q):
        p = (user_T_base[None] @ fk(robot, q, g))[:, :3, 3]
        return np.linalg.norm(p - path.positions, axis=1)

    before, after = norms(job.nominal.q), norms(job.compensation.q)
    for key, v in (("uncompensated", before), ("compensated", after)):
        d = s["deviation"][key]
        assert d["mean_mm"] == pytest.approx(v.mean(), abs=1e-9)
        assert d["median_mm"] == pytest.approx(np.median(v), abs=1e-9)
        assert d["p95_mm"] == pytest.approx(np.percentile(v, 95), abs=1e-9)
        assert d["max_mm"] == pytest.approx(v.max(), abs=1e-9)
        assert d["beyond_tolerance"] == np.flatnonzero(v > 0.05).tolist()
    assert s["deviation"]["uncompensated"]["mean_mm"] > 1.0
    assert s["deviation"]["compensated"]["max_mm"] < 1e-9
    # rounding: the program as written, read back, through the identified robot
    back = read_program(cp.written.paths[0])
    q_back = robot.from_controller(np.deg2rad(back.joints_deg))
    T_solved = fk(robot, job.compensation.q, g)
    rnd = np.linalg.norm(fk(robot, q_back, g)[:, :3, 3] - T_solved[:, :3, 3], axis=1)
    assert s["rounding"]["max_mm"] == pytest.approx(rnd.max(), abs=1e-12)
    assert 0 < s["rounding"]["max_mm"] < 1e-3 and s["rounding"]["float32_max_mm"] < 1e-3
    assert s["points"] == len(path) and s["branch"] == job.nominal.label
    assert s["tool_rotation_deg"] == job.nominal.tool_rotation_deg
    assert s["program"]["files"] == [str(p) for p in cp.written.paths]
    import hashlib
    assert s["calibration"]["sha256"] == hashlib.sha256(cal.read_bytes()).hexdigest()
    assert s["residual"]["position_max_mm"] < 1e-9
    assert s["figures"] == [p.name for p in files.figures]
    assert isinstance(s["deviation"]["uncompensated"]["max_mm"], float)


def test_html_is_self_contained_and_escaped(written):
    *_, files = written
    text = files.html.read_text()
    assert text.count('src="data:image/png;base64,') == 4
    assert "LE &lt;TEST&gt; &amp; co" in text and "<TEST>" not in text
    assert "http" not in text  # nothing fetched from anywhere


def test_summary_is_deterministic(robot, written, tmp_path):
    job, cp, cal, files = written
    a = report.write_json(tmp_path / "a.json", report.compensation_summary(
        job, cp, tolerance_mm=0.05, calibration=cal))
    s = json.loads(a.read_text())
    s["figures"] = [p.name for p in files.figures]
    b = report.write_json(tmp_path / "b.json", s)
    assert b.read_bytes() == files.summary.read_bytes()
    series = [report.Series("x", job.uncompensated, "red")]
    p1 = report.figure_histograms(series, tmp_path / "h1.png", 0.05)
    p2 = report.figure_histograms(series, tmp_path / "h2.png", 0.05)
    assert p1.read_bytes() == p2.read_bytes()


def test_check_report(robot, tmp_path):
    cell, path = load_cell(), leading_edge_path(60)
    res = check_program(robot, path, cell, Geometry(TABLE2), tolerance_mm=2.0)
    files = report.write_check_report(tmp_path, res)
    s = json.loads(files.summary.read_text())
    assert list(s["deviation"]) == ["mean_mm", "median_mm", "p95_mm", "max_mm", "normal_max_mm",
                                    "tangential_max_mm"]
    n = res.deviation.norm
    assert s["deviation"]["max_mm"] == pytest.approx(n.max(), abs=1e-12)
    assert s["beyond_tolerance"] == np.flatnonzero(n > 2.0).tolist()
    assert s["beyond_tolerance_count"] == len(s["beyond_tolerance"])
    assert s["within_tolerance"] is (len(s["beyond_tolerance"]) == 0)
    assert s["program"] is None and s["checked"].startswith("nominal IK")
    assert len(files.figures) == 3
    for p in files.figures:
        _png_ok(p)
    assert "Misplacement check" in files.html.read_text()


def _runs_to_indices(csv_text, name):
    """The indices of list ``name`` of a points.csv (its runs expanded)."""
    rows = [r.split(",") for r in csv_text.splitlines()[1:]]
    return [i for n, a, b in rows if n == name for i in range(int(a), int(b) + 1)]


def test_long_lists_are_cut_to_the_worst_points(written, monkeypatch, tmp_path):
    """summary.json holds at most LISTED_POINTS indices per list (the worst beyond the
    tolerance, ascending; an issue's first), with the count; points.csv holds every one."""
    job, cp, cal, _ = written
    monkeypatch.setattr(report, "LISTED_POINTS", 7)
    s = report.compensation_summary(job, cp, tolerance_mm=0.05, calibration=cal)
    norm = job.uncompensated.norm
    beyond = np.flatnonzero(norm > 0.05)
    assert len(beyond) > 7
    d = s["deviation"]["uncompensated"]
    worst = sorted(np.argsort(-norm)[:7].tolist())
    assert d["beyond_tolerance"] == worst and d["beyond_tolerance_count"] == len(beyond)
    assert d["beyond_tolerance_complete"] is False and s["point_lists"] == "points.csv"
    c = s["deviation"]["compensated"]
    assert c["beyond_tolerance"] == [] and c["beyond_tolerance_complete"] is True
    lists = report.compensation_point_lists(job, 0.05)
    assert list(lists) == ["deviation.uncompensated.beyond_tolerance"]
    text = report.write_point_lists(tmp_path / "points.csv", lists).read_text()
    assert _runs_to_indices(text, "deviation.uncompensated.beyond_tolerance") == beyond.tolist()
    assert report.index_runs(np.array([0, 1, 2, 5, 7, 8])).tolist() == [[0, 2], [5, 5], [7, 8]]
    issue = type("Issue", (), {"kind": "jump", "blocking": True, "indices": np.arange(3, 40, 2),
                               "describe": lambda self: "a jump"})()
    (i,) = report.issue_dicts([issue])
    assert i["indices"] == list(range(3, 17, 2)) and i["count"] == 19
    assert i["indices_complete"] is False
    monkeypatch.setattr(report, "LISTED_POINTS", 1000)  # a short path: complete, no file
    s = report.compensation_summary(job, cp, tolerance_mm=0.05, calibration=cal)
    assert s["deviation"]["uncompensated"]["beyond_tolerance"] == beyond.tolist()
    assert s["point_lists"] is None


def test_check_report_cuts_its_list_and_writes_every_point(robot, monkeypatch, tmp_path):
    res = check_program(robot, leading_edge_path(40), load_cell(), Geometry(TABLE2),
                        tolerance_mm=1.0)
    monkeypatch.setattr(report, "LISTED_POINTS", 5)
    files = report.write_check_report(tmp_path, res)
    s = json.loads(files.summary.read_text())
    n = res.deviation.norm
    assert s["beyond_tolerance_count"] == len(res.beyond) > 5
    assert s["beyond_tolerance"] == sorted(res.beyond[np.argsort(-n[res.beyond])[:5]].tolist())
    assert s["beyond_tolerance_complete"] is False and s["point_lists"] == "points.csv"
    text = (tmp_path / "points.csv").read_text()
    assert _runs_to_indices(text, "beyond_tolerance") == res.beyond.tolist()


def test_magnification_is_round_and_stated():
    assert report.magnification(100.0, 1.0) == 20.0
    assert report.magnification(100.0, 0.003) == 5000.0
    assert report.magnification(100.0, 30.0) == 1.0  # never shrinks
    assert report.magnification(100.0, 0.0) == 1.0


def test_user_frame_vectors_and_json_cleaning():
    T = np.tile(np.eye(4), (3, 1, 1))
    R = np.tile(np.eye(4), (3, 1, 1))
    R[:, :3, 3] = [[1.0, 0, 0], [0, 2.0, 0], [0, 0, 3.0]]
    base_T_user = np.eye(4)
    base_T_user[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]  # user x = base y
    d = report.in_user_frame(deviation(T, R), base_T_user)
    np.testing.assert_allclose(d.vector, [[0, -1, 0], [2, 0, 0], [0, 0, 3]], atol=1e-15)
    doc = {"a": np.float32(1.5), "b": np.array([1, 2]), "c": np.nan, "d": np.bool_(True)}
    assert report.to_jsonable(doc) == {"a": 1.5, "b": [1, 2], "c": None, "d": True}


def test_generic_html_report(tmp_path):
    png = report.figure_histograms([report.Series("s", deviation(
        np.tile(np.eye(4), (5, 1, 1)), np.tile(np.eye(4), (5, 1, 1))), "k")], tmp_path / "f.png")
    sec = report.Section("Heading <1>", ["para & text"],
                         [report.Table(["a", "b"], [[1, 0.123456789], ["x", float("nan")]], "cap")],
                         [(png, "a figure")])
    out = report.write_html_report(tmp_path / "sub", "Title", [sec])
    text = out.read_text()
    assert "<h2>Heading &lt;1&gt;</h2>" in text and "<p>para &amp; text</p>" in text
    assert "<td>0.1235</td>" in text and "<td>-</td>" in text and "<caption>cap</caption>" in text
    assert text.count("data:image/png;base64,") == 1


def test_calibration_report_says_things_once_and_in_its_own_words(robot, tmp_path):
    """No raw scipy message as the status, no "start" row equal to the "before" row, the
    per-point figure counts measured points (issue 17, 6)."""
    from ofpcomp.identify import identify
    from ofpcomp.measurements import simulate_study
    from ofpcomp.reports import _calibration as calreport

    targets = {"A": np.r_[0.0, 0, 150], "B": np.r_[100.0, 0, 120], "C": np.r_[0.0, 100, 120]}
    study = simulate_study(robot, truth="paper", seed=4, n_cal=12, n_val=1, noise_mm=0.02,
                           targets=targets)
    res = identify(study.cal, robot, method="lm", fit_frame=True, targets=targets)
    assert "`" not in res.message and res.message.startswith("converged (")
    rows = calreport._stats_rows(res.fit, "calibration")
    labels = [r[0] for r in rows]
    if calreport.same_stats(res.fit.get("start"), res.fit["before"]):
        assert labels == ["calibration, before", "calibration, after"]
    else:
        assert labels == ["calibration, start", "calibration, before", "calibration, after"]
    same = {"points": 3, "mean_mm": 1.0, "min_mm": 0.5, "max_mm": 2.0, "rms_mm": 1.2}
    fit = {"start": dict(same), "before": dict(same), "after": dict(same, mean_mm=0.1)}
    assert [r[0] for r in calreport._stats_rows(fit, "c")] == ["c, before", "c, after"]
    label = calreport.point_axis_label(res.poses.config)
    assert label.startswith("measured point (36 = 12 configurations x their reflectors")
    assert calreport.point_axis_label(np.arange(5)) == "configuration (-)"
