"""Cartesian programs, the kinematics and pipeline side (issue 14 items 4-6, cartcore): the
controller's nominal IK of a written configuration (branch + turns), the Cartesian spec of a
compensation job (poses, branches, programmed speeds)."""

import dataclasses

import numpy as np
import pytest

from ofpcomp.model import (branch_index, fk, ik_config, ik_family, load_robot,
                           singularity_distance)


def _windows(J_deg, style):
    """(n, 6, 2) turn windows of controller joints ``J_deg`` (n, 6) as each controller writes
    them: FANUC turn numbers of axes 4..6 (``all``: of every axis), KUKA T bits of every axis,
    ABB quadrants cf1, cf4, cf6 (the interface file of issue 14)."""
    n = len(J_deg)
    W = np.full((n, 6, 2), np.nan)
    if style in ("fanuc", "all"):
        axes = [3, 4, 5] if style == "fanuc" else range(6)
        for k in axes:
            t = np.floor((J_deg[:, k] + 180.0) / 360.0)
            W[:, k] = np.stack([-180.0 + 360 * t, 180.0 + 360 * t], 1)
    elif style == "kuka":
        neg = J_deg < 0
        W[..., 0] = np.where(neg, -np.inf, 0.0)
        W[..., 1] = np.where(neg, 0.0, np.inf)
    elif style == "abb":
        for k in (0, 3, 5):
            cf = np.floor(J_deg[:, k] / 90.0)
            W[:, k] = np.stack([90.0 * cf, 90.0 * cf + 90.0], 1)
    return W


def _random(robot, n, seed):
    """(n, 6) model joints inside the limits, away from singular poses, with axes 4 and 6
    beyond +-180 deg where the robot allows it."""
    rng = np.random.default_rng(seed)
    q = robot.random_joints(8 * n, rng, margin=np.deg2rad(0.5))
    far = (singularity_distance(robot, q) > [0.05, 0.05, 50.0]).all(axis=1)
    q = q[far][:n]
    J = robot.to_controller(q)
    for k in (3, 5):  # a third of the points: the turn beyond 180 deg, where the range has it
        turned = J[:, k] + np.where(J[:, k] > 0, -2, 2) * np.pi
        use = (np.arange(n) % 3 == 0) & (turned > robot.lower[k]) & (turned < robot.upper[k])
        J[use, k] = turned[use]
    return robot.from_controller(J)


CASES = [("fanuc_m710ic50", "fanuc"), ("fanuc_r2000ic165f", "fanuc"),
         ("kuka_kr120r2500pro", "kuka"), ("abb_irb6640_185_280", "abb"), ("ur10", "all")]


@pytest.mark.parametrize("name,style", CASES)
def test_ik_config_recovers_the_joints_the_pose_came_from(name, style):
    """Independent random poses, every axis' turn written: branch and turns pin the joints."""
    robot = load_robot(name)
    q = _random(robot, 300, 1)
    J = np.rad2deg(robot.to_controller(q))
    beyond = np.abs(J[:, [3, 5]]).max(axis=1) > 180
    assert beyond.sum() > 20
    res = ik_config(robot, fk(robot, q), branch_index(robot, q), _windows(J, "all"))
    assert res.ok.all(), res.refused()
    assert np.abs(res.joints_deg - J).max() < 1e-9
    np.testing.assert_array_equal(res.branch, branch_index(robot, q))


@pytest.mark.parametrize("name,style", CASES)
def test_ik_config_along_a_path_in_each_controllers_configuration(name, style):
    """A random walk (a path, as a controller runs it) with the brand's own turn fields
    (FANUC t4..t6, KUKA T, ABB cf1/cf4/cf6): axes without one continue from the point before."""
    robot = load_robot(name)
    rng = np.random.default_rng(3)
    J0 = robot.to_controller(_random(robot, 1, 4)[0])
    J0[[3, 5]] = np.deg2rad(120.0)
    steps = rng.normal(0.0, np.deg2rad(0.3), (150, 6))
    steps[:, [3, 5]] = np.deg2rad(1.0)  # axes 4 and 6 wind on past 180 deg
    J = J0 + np.cumsum(steps, axis=0)
    q = robot.from_controller(J)
    inside = (robot.within_limits(q, np.deg2rad(0.5))
              & (singularity_distance(robot, q) > [0.05, 0.05, 50.0]).all(1))
    J = J[:np.argmin(inside) if not inside.all() else len(J)]
    assert len(J) > 60 and np.rad2deg(J[-1, [3, 5]]).min() > 180
    J = np.rad2deg(J)
    q = robot.from_controller(np.deg2rad(J))
    res = ik_config(robot, fk(robot, q), branch_index(robot, q), _windows(J, style),
                    start_deg=J[0])
    assert res.ok.all(), res.refused()
    assert np.abs(res.joints_deg - J).max() < 1e-9


def test_ik_config_numeric_family():
    robot = load_robot("fanuc_m710ic50")
    dh = robot.dh.copy()
    dh[2, 3] = 4.0  # a4 != 0: no closed form
    robot = dataclasses.replace(robot, dh=dh, name="offset_wrist")
    assert ik_family(robot) == "numeric"
    q = _random(robot, 6, 2)
    J = np.rad2deg(robot.to_controller(q))
    res = ik_config(robot, fk(robot, q), branch_index(robot, q), _windows(J, "all"))
    assert res.ok.all(), res.refused()
    assert np.abs(res.joints_deg - J).max() < 1e-9


def test_free_axes_follow_the_path_and_keep_the_branch():
    """No window: every axis continues from the point before (from the start position), and
    -1 keeps the branch of the point before - as a KRL LIN without S and T."""
    robot = load_robot("kuka_kr120r2500pro")
    t = np.linspace(0, 1, 40)[:, None]
    J = np.array([20.0, -80.0, 100.0, 150.0, 40.0, 160.0]) + t * [10, 5, -5, 60, 10, 80]
    q = robot.from_controller(np.deg2rad(J))
    b = np.full(40, -1)
    b[0] = branch_index(robot, q[:1])[0]
    res = ik_config(robot, fk(robot, q), b, None, start_deg=J[0])
    assert res.ok.all(), res.refused()
    assert np.abs(res.joints_deg - J).max() < 1e-9  # A4 to 210, A6 to 240: continued
    assert (res.branch == b[0]).all()
    # without a start and without any configuration: refused, not guessed
    res = ik_config(robot, fk(robot, q), np.full(40, -1))
    assert (res.status == "no-config").all() and np.isnan(res.joints_deg).all()
    assert "no configuration" in res.refused()


def test_refusals_name_window_limits_and_reach():
    robot = load_robot("kuka_kr120r2500pro")
    J = np.array([[10.0, -80.0, 100.0, 30.0, 40.0, 50.0],
                  [10.0, -80.0, 100.0, 30.0, 40.0, 50.0],
                  [10.0, -80.0, 100.0, 30.0, 40.0, 50.0],
                  [10.0, -80.0, 100.0, 30.0, 40.0, 50.0],
                  [10.0, -80.0, 100.0, 30.0, 135.0, 50.0]])  # A5 beyond its 130 deg
    q = robot.from_controller(np.deg2rad(J))
    T = fk(robot, q)
    W = _windows(J, "kuka")
    W[1, 5] = [-np.inf, 0.0]  # A6 written negative: -310 is inside the limits
    W[2, 4] = [-np.inf, 0.0]  # A5 written negative: -320 is beyond its limit
    W[0, 4] = [90.0, 180.0]  # a quadrant of A5 that no turn of its 40 deg reaches
    T[3, :3, 3] = [9000.0, 0.0, 0.0]  # out of reach
    b = branch_index(robot, q)
    res = ik_config(robot, T, b, W)
    assert list(res.status) == ["window", "ok", "limits", "unreachable", "limits"]
    assert abs(res.joints_deg[1, 5] - (50.0 - 360.0)) < 1e-9
    assert "points 1: no turn" in res.refused() and "points 3, 5: the joints" in res.refused()
    # a branch that the controller's IK gives elsewhere is not taken silently
    other = ik_config(robot, T[1:2], b[1:2] ^ 1, None)
    assert other.ok.all() and np.abs(other.joints_deg - J[1]).max() > 1.0


def _frames():
    """(base_T_user, flange_T_tcp) of a tilted user frame and a 200 mm tool."""
    from ofpcomp.base import xyzwpr_to_matrix
    return (xyzwpr_to_matrix(np.array([800.0, -150.0, 300.0, 3.0, -2.0, 25.0]), degrees=True),
            xyzwpr_to_matrix(np.array([10.0, 5.0, 200.0, 0.0, 15.0, 0.0]), degrees=True))


@pytest.mark.parametrize("name", [c[0] for c in CASES])
@pytest.mark.parametrize("refine_all", [False, True])
def test_float32_joints_are_the_ik_of_the_float32_poses(monkeypatch, name, refine_all):
    """The float32 read-back joints by one Newton step from the joints of the poses read
    (:func:`float32_joints`) against the controller's full IK of the float32 poses in the
    written configuration (closed form, polish, turns), on random poses of every bundled arm;
    joint rows pass as read. ``refine_all``: every row takes the refinement fallback."""
    import ofpcomp.compensation._cartesian as cart
    from ofpcomp.base import invert
    from ofpcomp.compensation import float32_joints, flange_poses, float32_poses, program_positions
    from ofpcomp.post import ReadProgram
    if refine_all:
        monkeypatch.setattr(cart, "FLOAT32_STEP_TOL_MM", 0.0)
    robot = load_robot(name)
    q = _random(robot, 200, 7)
    J = np.rad2deg(robot.to_controller(q))
    base_T_user, flange_T_tcp = _frames()
    T = invert(base_T_user)[None] @ fk(robot, q) @ flange_T_tcp[None]
    n = len(q)
    cart_rows = np.arange(n) % 10 != 3   # every tenth point a joint target
    W = _windows(J, "all")  # random poses: every turn written (no path to follow)
    b = branch_index(robot, q)
    read = ReadProgram(
        fmt="test", name="t", joints_deg=np.where(cart_rows[:, None], np.nan, J),
        speed=np.ones(n), speed_unit=np.full(n, "mm/s"), fine=np.zeros(n, bool),
        motion=np.full(n, "LIN"), source_file=np.zeros(n, int), source_line=np.arange(n) + 1,
        files=[], cartesian=cart_rows, user_T_tcp=np.where(cart_rows[:, None, None], T, np.nan),
        branch=np.where(cart_rows, b, -1), joint_window_deg=W)
    got_J, res = program_positions(robot, read, base_T_user, flange_T_tcp)
    assert res.ok.all(), res.refused()
    J32 = float32_joints(robot, read, base_T_user, flange_T_tcp, got_J, res)
    rows = np.flatnonzero(cart_rows)
    full = ik_config(robot, flange_poses(T, rows, base_T_user, flange_T_tcp, float32_poses),
                     b[rows], W[rows])
    assert full.ok.all(), full.refused()
    assert np.abs(J32[rows] - full.joints_deg).max() < 1e-10          # deg
    tcp = lambda Jd: fk(robot, robot.from_controller(np.deg2rad(Jd)))[:, :3, 3]
    assert np.abs(tcp(J32[rows]) - tcp(full.joints_deg)).max() < 1e-10  # mm
    assert np.array_equal(J32[~cart_rows], J[~cart_rows])
    moved = np.abs(J32[rows] - got_J[rows]).max(axis=1)
    assert (moved > 1e-8).mean() > 0.9  # the float32 poses are other poses: a real step


def test_float32_poses_are_the_nearest_rotation():
    """Newton-Schulz's polar factor against the SVD's ``U @ Vt`` of the float32 rotation."""
    from scipy.spatial.transform import Rotation
    from ofpcomp.compensation import float32_poses
    T = np.tile(np.eye(4), (500, 1, 1))
    T[:, :3, :3] = Rotation.random(500, random_state=3).as_matrix()
    T[:, :3, 3] = np.random.default_rng(2).uniform(-2000.0, 2000.0, (500, 3))
    got = float32_poses(T)
    X = T.astype(np.float32).astype(np.float64)
    U, _, Vt = np.linalg.svd(X[:, :3, :3])
    assert np.abs(got[:, :3, :3] - U @ Vt).max() < 2e-14
    assert np.abs(np.swapaxes(got[:, :3, :3], 1, 2) @ got[:, :3, :3] - np.eye(3)).max() < 2e-15
    assert np.array_equal(got[:, :3, 3], X[:, :3, 3]) and np.array_equal(got[:, 3], T[:, 3])
    assert np.abs(got[:, :3, :3] - T[:, :3, :3]).max() > 1e-9  # rounded, not the input


def test_polish_refines_only_the_rows_off_the_tolerance():
    """``_polish`` leaves solutions already within its tolerance as they are and refines the
    others as refining every row does (the closed forms' solutions of the bundled path meet
    the tolerance: the forward pass decides, not a step)."""
    import ofpcomp.model._ik_config as ikc
    from ofpcomp.model import refine
    robot = load_robot("kuka_kr120r2500pro")
    q = _random(robot, 60, 9)
    T = fk(robot, q) @ np.linalg.inv(robot.flange)  # DH frame-6 poses, as ik_config has them
    b = branch_index(robot, q)
    q0 = q.copy()
    q0[::3] += 1e-7   # a third off the pose
    got = q0.copy()
    ikc._polish(robot, T, b, got, np.ones(len(q), bool))
    ref = refine(robot, T @ robot.flange, q0, None, tol_mm=1e-12, tol_rad=1e-14, max_iter=3).q
    e = ikc.pose_error(T @ robot.flange, fk(robot, q0))
    done = (np.linalg.norm(e[:, :3], axis=1) <= 1e-12) & (np.linalg.norm(e[:, 3:], axis=1) <= 1e-14)
    assert done[1::3].mean() > 0.5 and not done[::3].any()
    assert np.array_equal(got[done], q0[done]) and np.array_equal(ref[done], q0[done])
    assert np.abs(got - ref).max() < 1e-13 and np.abs(got[::3] - q[::3]).max() < 1e-10



@pytest.mark.parametrize("name,mask", [("fanuc_m710ic50", 0), ("fanuc_r2000ic165f", 0),
                                       ("kuka_kr120r2500pro", 1), ("abb_irb6640_185_280", 1),
                                       ("ur10", 0)])
def test_the_formula_branch_tried_first_is_the_one_of_the_label(name, mask, monkeypatch):
    """On every reachable branch of random poses the closed form's branch k carries the label
    k ^ formula_mask (KUKA and ABB: the wrist bit the other way), so ``_pick`` finds nearly every
    solution in its first branch (few rows go on to all eight); what it gives is what solving
    all eight gives (``_pick_all``), bit for bit, random branches included."""
    import ofpcomp.model._ik_config as ikc
    from ofpcomp.model._ik import nominal_branches
    robot = load_robot(name)
    assert ikc.formula_mask(robot) == mask
    rng = np.random.default_rng(4)
    q = rng.uniform(robot.lower, robot.upper, (3000, 6))
    T = fk(robot, q) @ np.linalg.inv(robot.flange)
    br = nominal_branches(robot, T)
    label = branch_index(robot, np.nan_to_num(br.q))
    assert ((np.arange(8)[None] ^ label)[br.reachable] == mask).mean() > 0.999
    b = branch_index(robot, q)
    b[::5] = rng.integers(0, 8, len(b[::5]))
    fallback = []
    pick_all = ikc._pick_all

    def counted(robot, T, b, polish=True):
        fallback.append(len(T))
        return pick_all(robot, T, b, polish)

    monkeypatch.setattr(ikc, "_pick_all", counted)
    got, found = ikc._pick(robot, T, b)
    monkeypatch.undo()
    # the rows that fall back: those with no solution in their branch (out of reach), no more
    assert sum(fallback) <= (~found).sum() + 3
    want, found_all = ikc._pick_all(robot, T, b)
    assert np.array_equal(found, found_all) and found.mean() > 0.5
    assert np.array_equal(got[found], want[found])


# ---- item 2: the Cartesian targets of a compensation job --------------------------------------

def _windows_of(robot_name, J):
    style = {"fanuc": "fanuc", "kuka": "kuka", "abb": "abb"}[load_robot(robot_name).brand]
    return _windows(J, style)


def _job(cell_name, n=40, seed=5):
    """The first ``n`` points of a bundled blade path (its rapid link and first feed passes),
    with a FEDRAT change half way, compensated for a robot with deviations."""
    from conftest import ROOT, random_geometry
    from ofpcomp.compensation import compensate_path, load_cell
    from ofpcomp.paths import read
    cell = load_cell(cell_name) if cell_name else load_cell()
    robot = load_robot(cell.robot)
    path = read(ROOT / "paths" / "rotor37_pressure.apt")
    path = path.select(np.arange(len(path)) < n)
    feed = np.array(path.feed, float)
    feed[n // 2:] = 8.0  # a FEDRAT/480,MMPM half way
    path = dataclasses.replace(path, feed=feed)
    assert path.is_rapid.any() and (~path.is_rapid[1:]).sum() > n // 2
    g = random_geometry(np.random.default_rng(seed), frames=False)
    return compensate_path(robot, path, cell, g)


@pytest.mark.parametrize("cell_name", [None, "kuka_kr120r2500pro", "abb_irb6640_185_280"])
def test_cartesian_targets_give_back_the_compensated_joints_and_the_feed(cell_name):
    from ofpcomp.compensation import cartesian_targets, program_speeds
    from ofpcomp.model import Chain
    job = _job(cell_name)
    assert not job.blocking
    robot, cell = job.robot, job.cell
    feed = program_speeds(job.path, cell)
    tg = cartesian_targets(job, feed, cell.max_tcp_speed_mm_s)
    # the controller's nominal IK of each written pose and configuration: the compensated joints
    J = job.controller_joints_deg
    base_T_flange = tg.base_T_user @ tg.user_T_tcp @ np.linalg.inv(tg.flange_T_tcp)
    back = ik_config(robot, base_T_flange, tg.branch, _windows_of(cell.robot, J))
    assert back.ok.all(), back.refused()
    assert np.abs(back.joints_deg - J).max() < 1e-9
    # the real (identified) TCP moves at the feed while the controller runs its nominal TCP at
    # the programmed speed along the programmed segments
    p_real = Chain(robot, job.identified).fk(job.compensation.q)[:, :3, 3]
    t = np.linalg.norm(np.diff(tg.user_T_tcp[:, :3, 3], axis=0), axis=1) / tg.speed_mm_s[1:]
    v_real = np.linalg.norm(np.diff(p_real, axis=0), axis=1) / t
    cut = ~job.path.is_rapid[1:]
    np.testing.assert_allclose(v_real[cut], feed[1:][cut], rtol=1e-6)
    assert {20.0, 8.0} <= set(np.round(tg.speed_mm_s[1:][cut], 1))  # FEDRAT change honoured
    # the programmed speeds differ from the feed: the nominal path is not the real one
    assert np.abs(tg.speed_mm_s[1:][cut] / feed[1:][cut] - 1).max() > 1e-4
    np.testing.assert_array_equal(tg.speed_mm_s[~np.r_[False, cut]], feed[~np.r_[False, cut]])


def test_programmed_speeds_rule_for_short_segments():
    from ofpcomp.compensation import MIN_SEGMENT_MM, programmed_speeds
    p_theo = np.array([[0, 0, 0], [1, 0, 0], [1 + MIN_SEGMENT_MM / 2, 0, 0], [3, 0, 0.0]])
    p_prog = p_theo * [1.01, 1, 1] + [0, 0.001, 0]
    v = programmed_speeds(np.full(4, 10.0), p_prog, p_theo, np.array([0, 0, 0, 1], bool))
    np.testing.assert_allclose(v, [10.0, 10.1, 10.0, 10.0])  # approach, scaled, too short, rapid


def test_a_programmed_speed_above_the_cell_maximum_is_refused():
    from ofpcomp.base import InputError
    from ofpcomp.compensation import cartesian_targets, program_speeds
    job = _job(None, n=12)
    feed = program_speeds(job.path, job.cell)
    with pytest.raises(InputError, match="programmed speed .* above the cell's max_tcp_speed"):
        cartesian_targets(job, feed, 0.999 * feed.max())


# ---- item 4: the read-back proof (on a program read as the readers give it) -------------------

def _as_read(job, tg, decimals=4, speed_scale=1.0, style=None):
    """A ReadProgram of the Cartesian targets as a reader returns them: poses rounded to
    ``decimals`` mm (rotation to 1e-(decimals+1) deg through WPR), branch, turn windows of the
    robot's brand, speeds in mm/s (``speed_scale`` times the programmed ones)."""
    from ofpcomp.base import matrix_to_xyzwpr, xyzwpr_to_matrix
    from ofpcomp.post import ReadProgram
    n = len(tg.branch)
    xyzwpr = matrix_to_xyzwpr(tg.user_T_tcp, degrees=True)
    xyzwpr[:, :3] = np.round(xyzwpr[:, :3], decimals)
    xyzwpr[:, 3:] = np.round(xyzwpr[:, 3:], decimals + 1)
    J = job.controller_joints_deg
    W = _windows(J, style or {"fanuc": "fanuc", "kuka": "kuka", "abb": "abb"}[job.robot.brand])
    return ReadProgram(
        fmt="test", name="t", joints_deg=np.full((n, 6), np.nan),
        speed=tg.speed_mm_s * speed_scale, speed_unit=np.full(n, "mm/s"),
        fine=np.zeros(n, bool), motion=np.full(n, "LIN"), source_file=np.zeros(n, int),
        source_line=np.arange(n) + 1, files=[], cartesian=np.ones(n, bool),
        user_T_tcp=xyzwpr_to_matrix(xyzwpr, degrees=True), branch=tg.branch, joint_window_deg=W)


@pytest.mark.parametrize("cell_name", [None, "kuka_kr120r2500pro", "abb_irb6640_185_280"])
def test_prove_cartesian_measures_path_speed_and_turns(cell_name):
    from ofpcomp.base import SafetyError
    from ofpcomp.compensation import cartesian_targets, program_speeds, prove_cartesian
    job = _job(cell_name)
    feed = program_speeds(job.path, job.cell)
    tg = cartesian_targets(job, feed, job.cell.max_tcp_speed_mm_s)
    J, J32, proof = prove_cartesian(job, _as_read(job, tg), feed, job.fk_real)
    assert proof.joint_error_deg.max() < 1e-3
    assert proof.path.norm.max() < 1e-3 and proof.path.angle_deg.max() < 1e-3
    assert 0 < proof.speed_error_max < 1e-3  # 4 decimals of mm on segments of ~0.1-1 mm
    assert proof.frames == ("cell", "cell")
    assert np.abs(J32 - J).max() < 1e-2
    with pytest.raises(SafetyError, match=r"real TCP would move at .* CAM feed is 20 mm/s"):
        prove_cartesian(job, _as_read(job, tg, speed_scale=1.02), feed, job.fk_real)
    # the feed itself programmed (the nominal segments' lengths ignored) is measurably off
    read = _as_read(job, tg)
    read.speed = feed.copy()
    try:
        off = prove_cartesian(job, read, feed, job.fk_real)[2].speed_error_max
    except SafetyError:  # off by more than 1 % on some segment
        off = 1.0
    assert off > 1e-4


def test_prove_cartesian_refuses_a_wrong_configuration():
    from ofpcomp.base import SafetyError
    from ofpcomp.compensation import cartesian_targets, program_speeds, prove_cartesian
    job = _job("kuka_kr120r2500pro", n=12)
    feed = program_speeds(job.path, job.cell)
    tg = cartesian_targets(job, feed, job.cell.max_tcp_speed_mm_s)
    read = _as_read(job, tg)
    read.branch = read.branch ^ 1  # the other wrist: a solution, not the compensated one
    read.joint_window_deg[:] = np.nan
    with pytest.raises(SafetyError, match=r"point 1: .* not the compensated .*another solution"):
        prove_cartesian(job, read, feed, job.fk_real)
    read = _as_read(job, tg)
    read.joint_window_deg[3, 3] = [360.0, 720.0]  # a turn of A4 that is not reachable
    with pytest.raises(SafetyError, match="refuses points 4: the joints"):
        prove_cartesian(job, read, feed, job.fk_real)


# ---- item 3: --positions ----------------------------------------------------------------------

def test_positions_defaults_and_refusals():
    from ofpcomp.base import InputError
    from ofpcomp.compensation import resolve_positions
    assert resolve_positions("fanuc-ls", None) == "joint"
    assert resolve_positions("csv", None) == "joint"
    assert resolve_positions("kuka-krl", None) == resolve_positions("abb-rapid", None) == "cartesian"
    assert resolve_positions("fanuc-ls", "cartesian") == "cartesian"
    with pytest.raises(InputError, match="csv program holds controller joints"):
        resolve_positions("csv", "cartesian")
    with pytest.raises(InputError, match="'joint' or 'cartesian', got 'xyz'"):
        resolve_positions("kuka-krl", "xyz")


def test_cli_positions_cartesian_with_csv_exits_2_before_the_work(tmp_path, capsys):
    from conftest import ROOT
    from ofpcomp.cli._app import main
    with pytest.raises(SystemExit) as e:
        main(["compensate", str(ROOT / "paths" / "rotor37_leading_edge.apt"), "-o",
              str(tmp_path / "p.csv"), "--positions", "cartesian"])
    err = capsys.readouterr().err
    assert e.value.code == 2 and "csv program holds controller joints" in err
    assert not list(tmp_path.iterdir())


# ---- item 5: check --program on Cartesian programs --------------------------------------------

def test_check_a_cartesian_program_against_its_path_and_on_its_own():
    from ofpcomp.compensation import cartesian_targets, check_program, program_speeds
    job = _job("abb_irb6640_185_280", n=30)
    feed = program_speeds(job.path, job.cell)
    read = _as_read(job, cartesian_targets(job, feed, job.cell.max_tcp_speed_mm_s))
    geometry = job.identified
    res = check_program(job.robot, job.path, job.cell, geometry, read)
    assert res.frames == ("cell", "cell") and res.reference == "path"
    assert res.deviation.norm.max() < 1e-3 and not res.blocking and res.within_tolerance
    np.testing.assert_allclose(res.q, job.compensation.q, atol=1e-6)
    # no path: the program's own nominal TCP is the reference, the identified robot is off it
    alone = check_program(job.robot, None, job.cell, geometry, read)
    assert alone.reference == "program" and len(alone.path) == len(read.branch)
    assert alone.deviation.norm.max() > 0.05 and len(alone.beyond) == 0 and not alone.blocking
    # a written configuration the controller cannot take is an unreachable (blocking) point
    read.joint_window_deg[4, 0] = [90.0, 180.0]  # cf1 = 1: J1 in [90, 180)
    bad = check_program(job.robot, job.path, job.cell, geometry, read)
    (issue,) = [i for i in bad.issues if i.kind == "unreachable"]
    assert issue.blocking and list(issue.indices) == [4] and "turn" in issue.message


def test_check_frames_fanuc_world_frame_and_warnings():
    from ofpcomp.compensation import check_frames, load_cell
    cell = load_cell()
    read = dataclasses.replace(_fake_read(), fmt="fanuc-ls", uframe=0, utool=3)
    base_T_user, flange_T_tcp, src, warn = check_frames(read, cell)
    assert src == ("UF 0", "cell") and np.array_equal(base_T_user, np.eye(4)) and not warn
    read = dataclasses.replace(read, uframe=4)
    src, warn = check_frames(read, cell)[2:]
    assert src == ("cell", "cell") and "user frame 4" in warn[0]
    T = np.eye(4)
    T[:3, 3] = [1, 2, 3]
    read = dataclasses.replace(read, fmt="kuka-krl", base_T_user=T)
    base_T_user, _, src, warn = check_frames(read, cell)
    assert src == ("program", "cell") and np.array_equal(base_T_user, T) and not warn


def _fake_read():
    from ofpcomp.post import ReadProgram
    n = 2
    return ReadProgram(fmt="x", name="x", joints_deg=np.zeros((n, 6)), speed=np.zeros(n),
                       speed_unit=np.full(n, "%"), fine=np.zeros(n, bool),
                       motion=np.full(n, "J"), source_file=np.zeros(n, int),
                       source_line=np.arange(n), files=[])


def _two_point_program(robot, J_deg, motion="L"):
    """A Cartesian program of the points of controller joints ``J_deg`` (k, 6), UF 0, the cell's
    tool, as a reader gives it."""
    from ofpcomp.compensation import load_cell
    from ofpcomp.post import ReadProgram
    from ofpcomp.model import Chain
    k = len(J_deg)
    q = robot.from_controller(np.deg2rad(J_deg))
    T = Chain(robot).fk(q) @ load_cell().flange_T_tcp
    return ReadProgram(fmt="fanuc-ls", name="two", joints_deg=np.full((k, 6), np.nan),
                       speed=np.full(k, 100.0), speed_unit=np.full(k, "mm/sec"),
                       fine=np.ones(k, bool), motion=np.array(["J"] + [motion] * (k - 1)),
                       source_file=np.zeros(k, int), source_line=np.arange(k) + 1, files=[],
                       uframe=0, utool=1, cartesian=np.ones(k, bool), user_T_tcp=T,
                       branch=branch_index(robot, q), joint_window_deg=_windows(J_deg, "fanuc"))


def test_check_without_a_path_samples_the_linear_moves():
    from ofpcomp.compensation import check_program, load_cell
    robot, cell = load_robot("fanuc_m710ic50"), load_cell()
    J = np.array([[0.0, 10.0, -10.0, 20.0, -60.0, 10.0], [30.0, 30.0, 0.0, 40.0, -50.0, 30.0]])
    res = check_program(robot, None, cell, None, _two_point_program(robot, J))
    assert res.reference == "program" and res.frames == ("UF 0", "cell")
    assert not res.issues, [i.describe() for i in res.issues]  # 30 deg apart, sampled: no jump
    np.testing.assert_allclose(np.rad2deg(robot.to_controller(res.q)), J, atol=1e-9)
    # the same end point in the other wrist: the line cannot be run in the start's configuration
    J[1, 3:] = [J[1, 3] - 180.0, -J[1, 4], J[1, 5] - 180.0]
    bad = check_program(robot, None, cell, None, _two_point_program(robot, J))
    assert bad.blocking and all(list(i.indices) == [1] for i in bad.blocking)
    assert {i.kind for i in bad.blocking} & {"unreachable", "singular", "jump"}


@pytest.mark.parametrize("name", ["EXAMPLE.LS", "TMPA.LS"])
def test_shared_fanuc_samples_check_without_an_error_exit(name, capsys):
    """Anyone's Cartesian FANUC programs (written for another robot and tool): checked on their
    own against the bundled cell - a verdict (exit 0 or 1, UNSAFE naming the points), never an
    input error."""
    from conftest import SAMPLES
    from ofpcomp.cli._app import main
    with pytest.raises(SystemExit) as e:
        main(["check", "--program", str(SAMPLES / "fanuc_ls" / name)])
    out, err = capsys.readouterr()
    assert e.value.code in (0, 1) and not err, err
    assert "on its own" in out and "Cartesian positions turned into joints" in out


def test_linear_move_samples_lie_on_the_line_and_the_rotation_axis():
    from ofpcomp.base import rotation_vector, xyzwpr_to_matrix
    from ofpcomp.compensation._check import _rodrigues
    rng = np.random.default_rng(9)
    R = xyzwpr_to_matrix(np.c_[np.zeros((50, 3)), rng.uniform(-3, 3, (50, 3))])[:, :3, :3]
    np.testing.assert_allclose(_rodrigues(rotation_vector(R)), R, atol=1e-12)
    np.testing.assert_allclose(_rodrigues(np.zeros((1, 3))), np.eye(3)[None], atol=0)


def test_cli_compensate_kuka_writes_a_proven_cartesian_program_by_default(tmp_path, capsys):
    from conftest import ROOT
    from ofpcomp.cli._app import main
    with pytest.raises(SystemExit) as e:
        main(["compensate", str(ROOT / "paths" / "rotor37_leading_edge.apt"), "--cell",
              "kuka_kr120r2500pro", "-o", str(tmp_path / "le.src"), "-q"])
    out = capsys.readouterr().out
    assert e.value.code == 0
    assert "kuka-krl, cartesian positions" in out and "real TCP speed within" in out
    assert "user frame from the program, tool from the program" in out
    assert "LIN" in (tmp_path / "le.src").read_text()
