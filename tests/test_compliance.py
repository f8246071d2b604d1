"""Joint compliance under gravity: torque model, identification, calibration file, compensation."""

import json

import numpy as np
import pytest

from ofpcomp.calibration import Calibration, load_calibration
from ofpcomp.compensation import load_cell
from ofpcomp.compensation import check_program
from ofpcomp.cli._app import main
from ofpcomp.model import (G, UNIT, JointCompliance, MassModel, compliant_fk, gravity_torque,
    link_frames, mass_model, unload)
from ofpcomp.base import InputError, rotation_angle
from ofpcomp.identify import identify
from ofpcomp.identify import Points, Problem
from ofpcomp.model import Chain
from ofpcomp.measurements import Measurements, paper_truth
from ofpcomp.model import Geometry
from ofpcomp.compensation import compensate_path
from ofpcomp.model import load_robot
from ofpcomp.paths import ToolPath

STIFF = [1e7, 5e6, 2e6, 2e6]


@pytest.fixture(scope="module")
def mass(robot):
    return mass_model(robot)


def _potential(robot, mass, q):
    """Potential energy (J) of links and payload: sum m g z."""
    R, p = link_frames(robot, q)
    com = p[1:] + np.einsum("jnab,jb->jna", R[1:], mass.link_com_mm)
    pay = p[6] + R[6] @ mass.payload_com_mm
    return G * 1e-3 * ((mass.link_mass_kg[:, None] * com[:, :, 2]).sum(0)
                       + mass.payload_kg * pay[:, 2])


@pytest.mark.parametrize("name", ["fanuc_m710ic50", "fanuc_r2000ic165f"])
def test_torque_is_minus_the_gradient_of_the_potential(name, rng):
    robot = load_robot(name)
    m = mass_model(robot)
    q = robot.random_joints(200, rng)
    tau = gravity_torque(robot, m, q)
    h = 1e-6
    fd = np.stack([-(_potential(robot, m, q + h * e) - _potential(robot, m, q - h * e)) / (2 * h)
                   for e in np.eye(6)], axis=1)
    scale = np.abs(tau).max()
    np.testing.assert_allclose(tau, fd, atol=1e-9 * scale)
    assert np.abs(tau[:, 0]).max() < 1e-9 * scale  # upright arm: J1 carries no gravity torque
    assert np.abs(tau[:, 1]).max() > 1000.0  # J2 of a 500 kg arm: kN m


def test_torque_of_a_point_is_the_same_alone_or_in_a_batch(robot, mass, rng):
    """Every point's torque is computed on its own (component rows, no per-batch BLAS call):
    the same bits whatever the chunk it falls in."""
    q = robot.random_joints(9, rng)
    tau = gravity_torque(robot, mass.with_payload(12.0, [5.0, -3.0, 140.0]), q)
    alone = [gravity_torque(robot, mass.with_payload(12.0, [5.0, -3.0, 140.0]), q[i:i + 1])
             for i in range(len(q))]
    assert np.vstack(alone).tobytes() == np.ascontiguousarray(tau).tobytes()


def test_torque_of_one_point_mass_by_hand(robot):
    # only the payload, 10 kg 1 m out along the faceplate z; forearm horizontal at q = 0:
    # the payload hangs at x = 150 + 1016 + 175 + 1000 mm from J1 axis, J2 axis at x = 150
    m = MassModel(np.zeros(6), np.zeros((6, 3)), 10.0, [0.0, 0.0, 1000.0])
    tau = gravity_torque(robot, m, np.zeros((1, 6)))[0]
    lever = (150 + 1016 + 175 + 1000 - 150) * 1e-3
    assert abs(abs(tau[1]) - 10 * G * lever) < 1e-9
    assert abs(abs(tau[2]) - 10 * G * lever) < 1e-9
    assert abs(abs(tau[4]) - 10 * G * 1.175) < 1e-9  # J5 axis horizontal, 1175 mm in
    assert abs(tau[3]) < 1e-9  # J4 axis along the load's line: no torque


def test_compliant_fk_matches_problem_and_jacobian(robot, mass, rng):
    q = robot.random_joints(25, rng)
    n = len(q)
    pts = Points(np.repeat(q, 2, 0), np.zeros((2 * n, 3)), np.ones(2 * n, int),
                 np.tile([0, 1], n), np.repeat(np.arange(n), 2), [[]] * (2 * n))
    x = np.zeros(46)
    x[:30] = rng.normal(0, 1e-3, 30)
    x[30:36] = [100, 200, 300, 0.1, 0.2, 0.3]
    x[36:42] = [10, 20, 100, -30, 5, 80]
    x[42:] = 1e-6 / np.array(STIFF) / UNIT
    prob = Problem(robot, pts, ("A", "B"), x, np.ones(46, bool), mass)
    jc = JointCompliance(x[42:] * UNIT, mass)
    g = Geometry(x[:30].reshape(5, 6), x[30:36], np.r_[x[36:39], 0, 0, 0])
    T = compliant_fk(robot, g, jc, q)
    P = prob.points_batch(x[None])[0].T
    np.testing.assert_allclose(P[::2], T[:, :3, 3], atol=1e-9)
    np.testing.assert_allclose(prob.model.jacobian(x)[0], P, atol=1e-9)
    P2 = prob.points_batch(np.stack([x, x * 1.01]))
    np.testing.assert_allclose(P2[0].T, P, atol=1e-9)
    r, J = prob.jacobian(x)
    h = 1e-3  # mrad/kN.m: deflections of 1e-3 .. 1e-2 mrad
    for k in range(42, 46):  # the compliance columns against central differences
        e = np.zeros(46)
        e[k] = h
        fd = (prob.residual(x + e) - prob.residual(x - e)) / (2 * h)
        np.testing.assert_allclose(J[:, k], fd, atol=1e-6 * np.abs(fd).max())
    assert prob.names[42:] == ("compliance2", "compliance3", "compliance4", "compliance5")


def _sim(robot, truth, jc, n, seed, noise, targets):
    rng = np.random.default_rng(seed)
    q = robot.random_joints(n, rng, margin=np.deg2rad(1))
    T = Chain(robot, truth).fk(jc.loaded(robot, q))
    names = list(targets)
    P = np.stack([T[:, :3, 3] + T[:, :3, :3] @ targets[t] for t in names], axis=1).reshape(-1, 3)
    if noise:
        P = P + rng.normal(0, noise, P.shape)
    return Measurements(np.repeat(q, len(names), 0), P, np.tile(np.array(names, object), n),
                        None, None, "model")


@pytest.fixture(scope="module")
def study(robot, mass):
    truth = Geometry(paper_truth().dh, [300.0, -200.0, 100.0, 0.01, -0.02, 0.03])
    jc = JointCompliance.from_stiffness(STIFF, mass)
    targets = {"A": np.array([40.0, 0, 120]), "B": np.array([0.0, 60, 150]),
               "C": np.array([-50.0, -30, 100])}
    return truth, jc, targets


def test_noise_free_recovery(robot, mass, study):
    truth, jc, targets = study
    cal = _sim(robot, truth, jc, 40, 1, 0.0, targets)
    val = _sim(robot, truth, jc, 40, 2, 0.0, targets)
    res = identify(cal, robot, method="lm", validation=val, fit_frame=True, fit_target=True,
                   compliance=mass)
    got = res.calibration.compliance_model()
    np.testing.assert_allclose(got.compliance, jc.compliance, rtol=1e-6)
    assert res.validation["after"]["rms_mm"] < 1e-8
    assert got.identified.all()


def test_noisy_within_floor_and_better_than_geometric(robot, mass, study):
    truth, jc, targets = study
    noise = 0.01
    cal = _sim(robot, truth, jc, 60, 3, noise, targets)
    val = _sim(robot, truth, jc, 200, 4, noise, targets)
    comp = identify(cal, robot, method="lm", validation=val, fit_frame=True, fit_target=True,
                    compliance=mass)
    geo = identify(cal, robot, method="lm", validation=val, fit_frame=True, fit_target=True)
    # the floor with the true noise: estimate uncertainty at the poses plus the readings' noise
    floor = np.sqrt(comp.floor["validation_rms_mm"] ** 2 * (noise / comp.noise["sigma_mm"]) ** 2
                    + 3 * noise**2)
    after = comp.validation["after"]["rms_mm"]
    assert after <= 1.10 * floor, (after, floor)
    assert geo.validation["after"]["rms_mm"] >= 2.0 * after
    got = comp.calibration.compliance_model()
    # J2, J3 are resolved to a few per cent at this noise, and within 4 std of the truth
    np.testing.assert_allclose(got.compliance[:2], jc.compliance[:2], rtol=0.05)
    assert np.all(np.abs(got.compliance - jc.compliance) < 4 * got.std)


def test_calibration_json_round_trip(robot, mass, study, tmp_path):
    truth, jc, targets = study
    cal = _sim(robot, truth, jc, 30, 5, 0.0, targets)
    res = identify(cal, robot, method="lm", fit_frame=True, fit_target=True,
                   compliance=mass.with_payload(20.0))
    p = tmp_path / "cal.json"
    res.calibration.save(p)
    back = load_calibration(p, robot)
    a, b = res.calibration.compliance_model(), back.compliance_model()
    np.testing.assert_array_equal(a.compliance, b.compliance)
    np.testing.assert_array_equal(a.std, b.std)
    assert b.mass.payload_kg == 20.0
    np.testing.assert_array_equal(b.mass.link_com_mm, mass.link_com_mm)
    assert back.to_json() == res.calibration.to_json()
    doc = json.loads(p.read_text())
    assert doc["schema"] == "ofpcomp.calibration/1"
    assert doc["compliance"]["joints"] == [2, 3, 4, 5]
    np.testing.assert_array_equal(back.geometry().dh, res.calibration.geometry().dh)
    # an old file without the block still loads, rigid
    del doc["compliance"]
    p.write_text(json.dumps(doc))
    assert load_calibration(p).compliance_model() is None
    # a broken block is refused naming the file and the field
    doc["compliance"] = {"joints": [2, 3, 4, 5], "compliance_rad_per_Nm": [1, 2, 3]}
    p.write_text(json.dumps(doc))
    with pytest.raises(InputError, match="compliance_rad_per_Nm"):
        load_calibration(p)


def test_unload_inverts_the_deflection(robot, mass, rng):
    jc = JointCompliance.from_stiffness(STIFF, mass)
    q_l = robot.random_joints(500, rng)
    q, it = unload(robot, jc, q_l)
    np.testing.assert_allclose(jc.loaded(robot, q), q_l, atol=1e-14)
    assert it < 10


def test_unload_is_the_converged_fixed_point(robot, mass, rng):
    """unload's commands against the plain fixed point ``q <- q_l - dq(q)`` run far past
    convergence (an independent loop): the same to 1e-14 rad; its loaded joints are the bytes of
    ``loaded`` of the commands (the re-measuring takes them), and a point without joints (NaN)
    stays NaN without holding the others' passes."""
    jc = JointCompliance.from_stiffness(STIFF, mass)
    q_l = robot.random_joints(300, rng)
    q_l[7] = np.nan
    q, it, loaded = unload(robot, jc, q_l, loaded=True)
    ref = q_l.copy()
    for _ in range(30):
        ref = q_l - jc.deflection(robot, ref)
    ok = np.arange(len(q_l)) != 7
    assert np.abs(q[ok] - ref[ok]).max() <= 1e-14 and np.abs(q[ok] - q_l[ok]).max() > 1e-5
    assert np.array_equal(loaded, jc.loaded(robot, q), equal_nan=True)
    assert np.abs(loaded[ok] - q_l[ok]).max() <= 1e-14 and np.isnan(q[7]).all()
    assert it <= 3 and np.array_equal(unload(robot, jc, q_l)[0], q, equal_nan=True)


def test_deflection_tangent_is_the_derivative(robot, mass, rng):
    """The torque's derivative along joint directions against central differences of
    gravity_torque (every joint, a payload off the flange axis), and deflection_tangent's
    deflection the bytes of deflection."""
    from ofpcomp.model._compliance import _link_rows, _torque_tangent

    m = mass.with_payload(30.0, [10.0, 20.0, 150.0])
    q = robot.random_joints(40, rng)
    v = rng.normal(size=(40, 6))
    h = 1e-6
    fd = (gravity_torque(robot, m, q + h * v) - gravity_torque(robot, m, q - h * v)) / (2 * h)
    an = _torque_tangent(robot, m, _link_rows(robot, q), np.ascontiguousarray(v.T), 0, 6).T
    assert np.abs(an - fd).max() <= 1e-8 * np.abs(fd).max()
    jc = JointCompliance.from_stiffness(STIFF, m)
    d, dd = jc.deflection_tangent(robot, q)
    assert np.array_equal(d, jc.deflection(robot, q))
    size = np.linalg.norm(d, axis=1, keepdims=True)  # along the unit direction of dq
    u = d / size
    fd = size * (jc.deflection(robot, q + h * u) - jc.deflection(robot, q - h * u)) / (2 * h)
    assert np.abs(dd - fd).max() <= 1e-8 * np.abs(fd).max() and np.abs(dd).max() > 0


def _strip(n=300):
    s = np.linspace(0.0, 1.0, n)
    P = np.column_stack([-25 + 4 * np.sin(5 * s), 2 * np.cos(3 * s), 10 + 160 * s])
    a = np.column_stack([-np.ones(n), 0.3 * np.sin(4 * s), 0.1 * np.cos(2 * s)])
    return ToolPath(P, a / np.linalg.norm(a, axis=1, keepdims=True), name="STRIP")


def test_compensation_through_the_compliant_truth(robot, mass):
    jc = JointCompliance.from_stiffness(STIFF, mass)
    truth = Calibration(robot.name, paper_truth().dh, extra={"compliance": jc.to_dict()})
    cell = load_cell()
    path = _strip()
    job = compensate_path(robot, path, cell, truth)
    # the commanded joints through the true compliant robot reach the targets
    g = Geometry(paper_truth().dh, tool=cell.utool_geometry_rad)
    T = compliant_fk(robot, g, jc, job.compensation.q)
    assert np.linalg.norm(T[:, :3, 3] - job.base_T_tcp[:, :3, 3], axis=1).max() <= 1e-6
    assert job.compensated.norm.max() <= 1e-6  # the job's own prediction includes the sag
    assert not [i for i in job.issues if i.kind == "residual"]
    # the residuals re-measured from the fixed point's loaded joints and the deviation's own
    # distance and angle: the bytes of the compliant model's poses measured on their own
    c = job.compensation
    assert np.array_equal(c.position_residual,
                          np.linalg.norm(T[:, :3, 3] - job.base_T_tcp[:, :3, 3], axis=1))
    assert np.array_equal(c.rotation_residual,
                          rotation_angle(T[:, :3, :3], job.base_T_tcp[:, :3, :3]))
    # the same path compensated rigidly misses by the sag
    rigid = compensate_path(robot, path, cell, Calibration(robot.name, paper_truth().dh))
    T_r = compliant_fk(robot, g, jc, rigid.compensation.q)
    miss = np.linalg.norm(T_r[:, :3, 3] - job.base_T_tcp[:, :3, 3], axis=1)
    assert miss.max() > 0.05
    # the check predicts the reached pose with the sag
    chk = check_program(robot, path, cell, truth)
    T_n = compliant_fk(robot, g, jc, chk.q)
    np.testing.assert_allclose(cell.base_T_user[None] @ chk.user_T_reached, T_n, atol=1e-9)


def test_simulate_and_calibrate_commands(tmp_path, capsys):
    d = tmp_path / "sim"
    with pytest.raises(SystemExit) as ei:
        main(["simulate", str(d), "--compliance", "--stiffness", "1e7,5e6,2e6,2e6", "--seed", "2",
              "--n-cal", "40", "--n-val", "20"])
    assert ei.value.code == 0
    truth = load_calibration(d / "truth.json").compliance_model()
    np.testing.assert_allclose(truth.stiffness, STIFF, rtol=1e-12)
    out = tmp_path / "cal.json"
    with pytest.raises(SystemExit) as ei:
        main(["calibrate", str(d / "measurements_cal.csv"), "-o", str(out), "--validate",
              str(d / "measurements_val.csv"), "--compliance", "--method", "lm", "-q"])
    assert ei.value.code == 0
    text = capsys.readouterr().out
    assert "compliance (payload 50 kg): J2" in text
    got = load_calibration(out).compliance_model()
    np.testing.assert_allclose(got.compliance[:2], truth.compliance[:2], rtol=1e-4)
    with pytest.raises(SystemExit) as ei:
        main(["simulate", str(d), "--stiffness", "1,2,3,4"])
    assert ei.value.code == 2
    with pytest.raises(SystemExit) as ei:
        main(["simulate", str(d), "--compliance", "--stiffness", "1,2,-3,4"])
    assert ei.value.code == 2


def test_robot_without_mass_table(tmp_path, robot):
    from importlib import resources

    text = resources.files("ofpcomp.robots").joinpath("fanuc_m710ic50.toml").read_text()
    p = tmp_path / "nomass.toml"
    p.write_text(text[: text.index("[mass]")])
    r = load_robot(str(p))
    with pytest.raises(InputError, match=r"no \[mass\] table"):
        mass_model(r)
    p.write_text(text.replace("link_mass_kg = [201.0", "link_mass_kg = [-201.0"))
    with pytest.raises(InputError, match="non-negative"):
        mass_model(load_robot(str(p)))
