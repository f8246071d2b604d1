"""The real UR10 data (Fraunhofer IPA Series A, Leica + T-Mac) on a small subset: the import
preset, the '# robot:' line calibrate finds again, and the printed units. The subset is cut from
the data set at test time (in-repo copy, else ../shared; skipped without either)."""

import shutil
from pathlib import Path

import numpy as np
import pytest

from ofpcomp.base import InputError
from ofpcomp.cli._app import main
from ofpcomp.measurements import PRESETS, import_file

ROOT = Path(__file__).resolve().parents[1]
REL = Path("samples") / "measurements" / "ur10_ipa_leica_series_a" / "Series_A_measurements_grid.csv"
N_ROWS = 80


def _source() -> Path:
    # the in-repo copy, else ../shared beside the clone (or beside a worktree's parent folder)
    for p in (ROOT / REL, ROOT.parent / "shared" / REL, ROOT.parents[1] / "shared" / REL):
        if p.is_file():
            return p
    pytest.skip("UR10 Series A data not present")


@pytest.fixture(scope="module")
def subset(tmp_path_factory) -> Path:
    """The header and every 149th row of the 11,911 (80 grid poses spread over the series)."""
    lines = _source().read_bytes().split(b"\r\n")
    body = [ln for ln in lines[1:] if ln.strip()]
    out = tmp_path_factory.mktemp("ur10") / "series_a_subset.csv"
    out.write_bytes(b"\r\n".join([lines[0], *body[:: len(body) // N_ROWS][:N_ROWS]]) + b"\r\n")
    return out


def run(args, capsys):
    with pytest.raises(SystemExit) as ei:
        main([str(a) for a in args])
    out = capsys.readouterr()
    return ei.value.code, out.out, out.err


def test_preset_reads_the_layout(subset):
    meas = import_file(subset, preset="ipa-ur10")
    assert len(meas) == N_ROWS and meas.n_configurations == N_ROWS
    assert meas.joints == "controller" and meas.target is None
    # the first data row, read by hand: ';' separated, decimal comma, joints in rad, mm
    row = subset.read_text().splitlines()[1].split(";")
    q_rad = [float(c.replace(",", ".")) for c in row[7:13]]
    xyz = [float(c.replace(",", ".")) for c in row[14:17]]
    np.testing.assert_allclose(meas.joints_deg[0], np.rad2deg(q_rad), rtol=0, atol=1e-12)
    np.testing.assert_allclose(meas.xyz_mm[0], xyz, rtol=0, atol=1e-12)
    assert "decimal comma" in " ".join(meas.comments)


def test_preset_refuses_contradicting_options(subset):
    with pytest.raises(InputError, match="--preset ipa-ur10 sets --angle-unit 'rad'"):
        import_file(subset, preset="ipa-ur10", angle_unit="deg")
    with pytest.raises(InputError, match="--preset must be one of ipa-ur10"):
        import_file(subset, preset="nope")
    assert set(PRESETS) == {"ipa-ur10"}


def test_robot_line_holds_what_robot_was_given_and_calibrate_accepts_it(subset, tmp_path,
                                                                        capsys, monkeypatch):
    robot_file = tmp_path / "my_ur10.toml"
    shutil.copy(ROOT / "ofpcomp" / "robots" / "ur10.toml", robot_file)
    monkeypatch.chdir(tmp_path)
    code, out, err = run(["measurements", "import", subset, "-o", "m.csv", "--preset",
                          "ipa-ur10", "--robot", "my_ur10.toml"], capsys)
    assert code == 0, err
    assert "# robot: my_ur10.toml" in Path("m.csv").read_text()
    base = ["calibrate", "m.csv", "--fit-frame", "--fit-target", "--target-mm", "0,0,109", "-q",
            "--model", "geometric"]  # the fit figure below is the geometric model's
    for extra in ([], ["--robot", "my_ur10.toml"], ["--robot", "ur10"]):  # same name and table
        code, out, err = run([*base, "-o", "c.json", *extra], capsys)
        assert code == 0, (extra, err)
        assert "robot ur10" in out and "method lm" in out and "method auto: lm converged" in out
    # the fit of the real data: about the published reference (0.44 mm RMS on all 11,911)
    rms = float(out.split("RMS ")[1].split(" -> ")[1].split(" mm")[0])
    assert 0.2 < rms < 0.6
    code, out, err = run([*base, "-o", "c.json", "--robot", "fanuc_r2000ic165f"], capsys)
    assert code == 2 and "the file says robot 'my_ur10.toml'" in err
    # the file found next to the measurements when calibrate runs elsewhere
    monkeypatch.chdir(ROOT)
    code, out, err = run(["calibrate", tmp_path / "m.csv", "-o", tmp_path / "c2.json",
                          "--fit-frame", "--fit-target", "--target-mm", "0,0,109", "-q",
                          "--model", "geometric"], capsys)   # the file's lookup, not the ladder
    assert code == 0, err


def test_printed_std_carries_its_unit():
    from ofpcomp.identify._identifiability import Dependency

    assert "std would be 0.245 rad" in Dependency("dtheta5", "noise", std=0.245).describe()
    assert "std would be 23 mm" in Dependency("dd1", "noise", std=23.0).describe()
    assert "std would be 1.5 mm" in Dependency("target_x", "noise", std=1.5).describe()


def test_cv_prints_a_summary_and_the_table_only_with_verbose(subset, tmp_path, capsys):
    code, _, err = run(["measurements", "import", subset, "-o", tmp_path / "m.csv", "--preset",
                        "ipa-ur10", "--robot", "ur10"], capsys)
    assert code == 0, err
    base = ["calibrate", tmp_path / "m.csv", "-o", tmp_path / "c.json", "--fit-frame",
            "--fit-target", "--target-mm", "0,0,109", "--cv", "3", "--model", "geometric", "-q"]
    code, out, err = run(base, capsys)
    assert code == 0, err
    assert f"{N_ROWS} configurations: held out RMS per configuration median" in out
    assert "per configuration, RMS of its points" not in out and len(out.splitlines()) < 15
    code, out, err = run([*base, "--verbose"], capsys)
    assert code == 0, err
    assert "per configuration, RMS of its points" in out and len(out.splitlines()) > N_ROWS


def test_preset_puts_rows_in_time_order_and_blocked_cv_runs(subset, tmp_path, capsys):
    meas = import_file(subset, preset="ipa-ur10")
    note = next(c for c in meas.comments if c.startswith("rows sorted by time"))
    assert "column Timestamp" in note
    stamps = [int(ln.split(";")[0]) for ln in subset.read_text().splitlines()[1:]]
    order = np.argsort(stamps, kind="stable")
    first = subset.read_text().splitlines()[1 + order[0]].split(";")
    np.testing.assert_allclose(meas.joints_deg[0],
                               np.rad2deg([float(c.replace(",", ".")) for c in first[7:13]]))
    code, _, err = run(["measurements", "import", subset, "-o", tmp_path / "m.csv", "--preset",
                        "ipa-ur10", "--robot", "ur10"], capsys)
    assert code == 0, err
    for by, words in (("workspace", "3-fold by workspace blocks (16 equal-count k-d cells"),
                      ("time", "3-fold by time (contiguous stretches in file order)")):
        code, out, err = run(["calibrate", tmp_path / "m.csv", "-o", tmp_path / "c.json",
                              "--fit-frame", "--fit-target", "--target-mm", "0,0,109", "--cv", "3",
                              "--cv-by", by, "--model", "geometric", "-q"], capsys)
        assert code == 0, err
        assert f"cross-validation, {words}" in out
        held = float(out.split("held out RMS ")[1].split(" mm")[0])
        fit = float(out.split("(fit RMS ")[1].split(" mm")[0])
        assert held > fit  # held-out regions are harder than the fit
