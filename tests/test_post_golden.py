"""Golden files: a small fixed program per format must come out byte for byte as in tests/golden/.

After an intended change of the output, regenerate and review the diff:

    OFPCOMP_REGEN_GOLDEN=1 python -m pytest tests/test_post_golden.py
    git diff tests/golden/
"""

from __future__ import annotations

import os
import shutil
from datetime import datetime
from pathlib import Path

import numpy as np
import pytest

from ofpcomp.base import xyzwpr_to_matrix
from ofpcomp.post import ProgramSpec, read_program, write_program

GOLDEN = Path(__file__).resolve().parent / "golden"
REGEN = os.environ.get("OFPCOMP_REGEN_GOLDEN") == "1"

JOINTS = np.array([
    [0.0, -30.0, 15.0, 0.0, -45.0, 90.0],
    [0.5, -29.754321, 15.123456, -0.041, -45.2, 90.000004],
    [1.0, -29.5, 15.25, -0.08, -45.4, 89.99],
    [1.5, -29.25, 15.375, -0.12, -45.6, 89.98],
    [-123.456789, 100.0, -200.0, 359.999996, 1e-7, -450.0],
])
TARGETS = np.array([[1200.0, 10.0 * i, 500.0, 180.0, 0.0, 90.0 - i] for i in range(5)])
POSES = xyzwpr_to_matrix([[1200.0, 10.0 * i - 0.00004, -500.0 + 1e-9, 179.9, -0.3 * i,
                           -90.0 + 7.7 * i] for i in range(5)], degrees=True)
BRANCH = np.array([1, 3, 1, 5, 0])      # flip = axis 5 < 0 (the last: axis 5 = 0, either)
RAPID = np.array([False, False, True, False, False])
BASE_T_USER = xyzwpr_to_matrix([1500.0, -20.5, 300.25, 0.1, -0.2, 45.0], degrees=True)
FLANGE_T_TCP = xyzwpr_to_matrix([0.0, 0.5, 250.0, 0.0, -45.0, 0.0], degrees=True)

CASES = {
    "fanuc_ls": ("fanuc-ls", dict(name="golden", comment='blade 7 "rough"; pass 1!', uframe=2,
                                  utool=3, speed_mm_s=[50, 40, 40.4, 60, 25], cnt=100,
                                  date=datetime(2024, 5, 17, 8, 30, 5))),
    "fanuc_ls_split": ("fanuc-ls", dict(name="golden", comment="split", speed_mm_s=30,
                                        max_lines=5, date=datetime(2024, 5, 17, 8, 30, 5))),
    "kuka_krl": ("kuka-krl", dict(name="golden", comment="blade 7 rough; pass 1", uframe=2,
                                  utool=3, cnt=50)),
    "abb_rapid": ("abb-rapid", dict(name="golden", comment="blade 7 ! rough", tool_name="tGrind",
                                    wobj_name="wBlade", speed_mm_s=[50, 40, 40.4, 60, 25],
                                    zone_mm=1)),
    "csv": ("csv", dict(name="golden", targets_xyzwpr=TARGETS)),
    # Cartesian KRL / RAPID, split into modules (their texts made as byte matrices side by
    # side: the bytes of the render_records writers these files were made with)
    "kuka_krl_cartesian": ("kuka-krl", dict(
        name="golden", comment="cartesian", positions="cartesian", user_T_tcp=POSES,
        branch=BRANCH, rapid=RAPID, speed_mm_s=[50, 40, 40.4, 60, 25], zone_mm=0.5,
        max_lines=17, base_T_user=BASE_T_USER, flange_T_tcp=FLANGE_T_TCP)),
    "abb_rapid_cartesian": ("abb-rapid", dict(
        name="golden", comment="cartesian", positions="cartesian", user_T_tcp=POSES,
        branch=BRANCH, rapid=RAPID, speed_mm_s=[50, 40, 40.4, 60, 25], zone_mm=1,
        max_lines=19, base_T_user=BASE_T_USER, flange_T_tcp=FLANGE_T_TCP)),
}


@pytest.mark.parametrize("case", list(CASES))
def test_golden(tmp_path, case):
    fmt, kw = CASES[case]
    out = write_program(fmt, JOINTS, ProgramSpec(**kw), tmp_path)
    folder = GOLDEN / case
    if REGEN:
        shutil.rmtree(folder, ignore_errors=True)
        folder.mkdir(parents=True)
        for p in out.paths:
            shutil.copyfile(p, folder / p.name)
        pytest.skip(f"regenerated {folder}")
    expected = sorted(p.name for p in folder.iterdir())
    assert sorted(p.name for p in out.paths) == expected
    for p in out.paths:
        assert p.read_bytes() == (folder / p.name).read_bytes(), p.name
    # and the golden files read back to the values written
    back = read_program(folder / out.paths[0].name)
    if kw.get("positions") == "cartesian":
        assert np.array_equal(back.user_T_tcp, out.user_T_tcp)
        assert np.array_equal(back.joint_window_deg, out.joint_window_deg, equal_nan=True)
    else:
        assert np.array_equal(back.joints_deg, out.joints_deg)
