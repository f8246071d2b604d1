"""``ofpcomp simulate`` -> ``ofpcomp calibrate`` end to end; exit codes and one-line errors."""

import json
import subprocess
import sys

import numpy as np
import pytest

from ofpcomp.calibration import load_calibration
from ofpcomp.cli._app import main


def run(args, capsys):
    with pytest.raises(SystemExit) as ei:
        main([str(a) for a in args])
    out = capsys.readouterr()
    return ei.value.code, out.out, out.err


@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    d = tmp_path_factory.mktemp("sim")
    with pytest.raises(SystemExit) as ei:
        main(["simulate", str(d), "--seed", "4"])
    assert ei.value.code == 0
    return d


def test_simulate_writes_the_study(sim, capsys):
    assert sorted(p.name for p in sim.iterdir()) == [
        "measurements_cal.csv", "measurements_val.csv", "truth.json"]
    lines = (sim / "measurements_cal.csv").read_text().splitlines()
    assert lines[0] == "# robot: fanuc_m710ic50" and lines[3] == "j1,j2,j3,j4,j5,j6,x,y,z"
    assert len(lines) == 54
    truth = load_calibration(sim / "truth.json")
    assert truth.method == "truth" and truth.deviations[2, 0] == -0.7
    code, out, _ = run(["simulate", sim.parent / "again", "--seed", "4"], capsys)
    assert code == 0 and "wrote" in out
    for name in ("measurements_cal.csv", "measurements_val.csv", "truth.json"):
        assert (sim.parent / "again" / name).read_bytes() == (sim / name).read_bytes()


def test_calibrate_end_to_end_with_report(sim, tmp_path, capsys):
    out = tmp_path / "cal.json"
    rep = tmp_path / "rep"
    code, text, err = run(["calibrate", sim / "measurements_cal.csv", "-o", out, "--validate",
                           sim / "measurements_val.csv", "--method", "lm", "--report", rep,
                           "--model", "geometric"], capsys)
    assert code == 0, err
    assert err == ""
    assert "fixed: dd3: moves the points like -1 dd2; dalpha6: no effect" in text
    d = json.loads(out.read_text())
    assert d["schema"] == "ofpcomp.calibration/1" and d["method"] == "lm"
    assert d["validation"]["after"]["mean_mm"] < 1e-6 < d["validation"]["before"]["mean_mm"]
    assert d["input"]["file"] == "measurements_cal.csv"
    assert d["input"]["sha256"] == __import__("hashlib").sha256(
        (sim / "measurements_cal.csv").read_bytes()).hexdigest()
    truth = load_calibration(sim / "truth.json")
    cal = load_calibration(out)
    # dd3 is fixed (dd2 and da2 absorb it), dalpha6 does not move the flange centre
    free = np.array([n not in ("dd2", "dd3", "da2", "dalpha6")
                     for n in d["parameters"]["names"][:30]])
    np.testing.assert_allclose(cal.deviations.ravel()[free], truth.deviations.ravel()[free],
                               atol=1e-6)
    names = sorted(p.name for p in rep.iterdir())
    assert names == ["convergence.png", "errors_calibration.png", "errors_configurations.png",
                     "errors_validation.png", "histogram.png", "parameters.png", "report.html",
                     "summary.json"]
    html = (rep / "report.html").read_text()
    assert html.count("data:image/png;base64,") == 6 and "<table>" in html
    s = json.loads((rep / "summary.json").read_text())
    assert s["status"] == "converged" and len(s["poses"]["after_mm"]) == 50
    # same inputs, same bytes
    out2 = tmp_path / "cal2.json"
    run(["calibrate", sim / "measurements_cal.csv", "-o", out2, "--validate",
         sim / "measurements_val.csv", "--method", "lm", "--report", tmp_path / "rep2",
         "--model", "geometric"], capsys)
    assert out2.read_bytes() == out.read_bytes()
    for name in names:
        assert (tmp_path / "rep2" / name).read_bytes() == (rep / name).read_bytes(), name


def test_tracker_frame_reflectors_and_repeats(tmp_path, capsys):
    d = tmp_path / "raw"
    code, _, err = run(["simulate", d, "--frame-unknown", "--noise-mm", "0.01", "--repeats", "3",
                        "--target-mm", "A=0,0,150", "--target-mm", "B=80,0,120", "--n-cal", "30",
                        "--n-val", "20", "--joints", "model", "--seed", "2"], capsys)
    assert code == 0, err
    header = [ln for ln in (d / "measurements_cal.csv").read_text().splitlines()
              if not ln.startswith("#")][0]
    assert header == "q1,q2,q3,q4,q5,q6,x,y,z,target"
    out = tmp_path / "cal.json"
    code, text, err = run(["calibrate", d / "measurements_cal.csv", "-o", out, "--fit-frame",
                           "--fit-target", "--method", "lmde", "--max-iter", "20", "--validate",
                           d / "measurements_val.csv", "--model", "geometric", "--quiet"], capsys)
    assert code == 0, err
    assert "(repeat scatter)" in text
    assert "target[A]_z" in text  # reflector ids print as text, not as console markup
    cal = load_calibration(out)
    truth = load_calibration(d / "truth.json")
    np.testing.assert_allclose(cal.measurement_frame[:3], truth.measurement_frame[:3], atol=1.0)
    assert list(cal.targets) == ["A", "B"]
    doc = json.loads(out.read_text())
    assert doc["uncertainty"]["noise"]["repeat"]["groups"] == 60
    assert doc["validation"]["after"]["rms_mm"] < 0.05


@pytest.mark.parametrize(
    "args, words",
    [
        (["--method", "ga"], "--method must be one of auto, lm, de, lmde, sa"),
        (["--target-mm", "1,2"], "--target-mm must be X,Y,Z or NAME=X,Y,Z"),
        (["--robot", "fanuc_r2000ic165f"], "the file says robot 'fanuc_m710ic50'"),
        (["--robot", "kuka_kr120"], "kuka_kr120: no robot file here and no bundled robot"),
        (["--fix", "dzeta"], "cannot fix unknown parameter(s) dzeta"),
    ],
)
def test_bad_options_exit_2(sim, tmp_path, capsys, args, words):
    code, _, err = run(["calibrate", sim / "measurements_cal.csv", "-o", tmp_path / "c.json",
                        *args], capsys)
    assert code == 2
    assert err.count("\n") == 1 and words in err and "Traceback" not in err
    assert not (tmp_path / "c.json").exists()


def test_bad_csv_exit_2_names_file_and_line(sim, tmp_path, capsys):
    lines = (sim / "measurements_cal.csv").read_text().splitlines()
    cells = lines[6].split(",")
    cells[2] = "abc"
    lines[6] = ",".join(cells)
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join(lines) + "\n")
    code, _, err = run(["calibrate", bad, "-o", tmp_path / "c.json"], capsys)
    assert code == 2
    assert err == f"error: {bad}:7: column 'j3': 'abc' is not a number\n"


def test_too_few_poses_subprocess(tmp_path):
    p = tmp_path / "few.csv"
    p.write_text("q1,q2,q3,q4,q5,q6,x,y,z\n" + "".join(
        f"{k},{k},0,0,20,0,{1000 + k},0,500\n" for k in range(5)))
    r = subprocess.run([sys.executable, "-m", "ofpcomp", "calibrate", str(p), "-o",
                        str(tmp_path / "c.json"), "--method", "lm"],
                       capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 2
    assert r.stderr.startswith(f"error: {p}: 5 measured points") and r.stderr.count("\n") == 1
    assert "fewer than the 23 identifiable parameters need" in r.stderr
