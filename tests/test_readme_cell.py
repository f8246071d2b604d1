"""The README's cell session (the measured chain) runs as written, and the old session without
measured frames is refused with the remedy."""

import os
import re
import shlex
from pathlib import Path

import pytest

from ofpcomp.cli._app import main

ROOT = Path(__file__).resolve().parents[1]


def _session() -> list[list[str]]:
    text = (ROOT / "README.md").read_text()
    block = text[text.index("A typical cell session"):].split("```")[1]
    return [shlex.split(line)[1:] for line in block.splitlines() if line.startswith("ofpcomp ")]


def _run(args) -> int:
    try:
        main(args)
    except SystemExit as e:
        return int(e.code or 0)
    return 0


@pytest.fixture()
def cell_dir(tmp_path):
    os.symlink(ROOT / "paths", tmp_path / "paths")
    cwd = os.getcwd()
    os.chdir(tmp_path)
    yield tmp_path
    os.chdir(cwd)


def test_readme_cell_session_runs(cell_dir, capsys):
    cmds = _session()
    assert [c[0] for c in cmds] == ["simulate", "calibrate", "compensate", "check", "check"]
    for args in cmds:
        assert _run(args + ["--quiet"] if args[0] != "simulate" else args) == 0, args
    out = capsys.readouterr().out
    # the last check is the simulated real cell: mean and max of the program on the true robot
    row = re.findall(r"predicted\s+([\d.]+)\s+[\d.]+\s+[\d.]+\s+([\d.]+)", out)[-1]
    assert float(row[0]) < 0.03 and float(row[1]) < 0.05
    assert "leaves out" not in out


def test_old_session_without_measured_frames_is_refused(cell_dir, capsys):
    sim, cal, comp = _session()[:3]
    sim = [a for a in sim if a not in ("--datum-points", "6", "--tool-file")]
    assert _run(sim) == 0 and _run(cal + ["--quiet", "--method", "lm", "--model", "geometric"]) == 0
    capsys.readouterr()
    old = comp[:comp.index("--uframe-points")]
    assert _run(old + ["--quiet"]) == 2
    err = capsys.readouterr().err
    for text in ("dtheta1", "dd1", "dd6", "--uframe-points", "--utool-points",
                 "--accept-unobservable"):
        assert text in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not (cell_dir / "R37.ls").exists()


def test_batch_takes_the_measured_frames(cell_dir, capsys):
    sim, cal = _session()[:2]
    assert _run(sim) == 0 and _run(cal + ["--quiet", "--method", "lm", "--model", "geometric"]) == 0
    args = ["batch", "paths/rotor37_pressure.apt", "--calibration", "cal.json", "--quiet"]
    assert _run(args + ["--out", "old"]) == 2
    assert "--uframe-points" in capsys.readouterr().err and not (cell_dir / "old").exists()
    assert _run(args + ["--out", "new", "--uframe-points", "sim/uframe_points.csv",
                        "--utool-points", "sim/tool.csv"]) == 0
    assert (cell_dir / "new" / "summary.csv").exists()
