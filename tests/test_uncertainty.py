"""Calibration uncertainty carried to the path: propagation, file round trip, check and report."""

import dataclasses
import json

import numpy as np
import pytest

from ofpcomp.calibration import Calibration, load_calibration
from ofpcomp.base import InputError
from ofpcomp.identify import identify
from ofpcomp.model import Chain
from ofpcomp.measurements import simulate_study
from ofpcomp.model import Geometry
from ofpcomp.calibration import dh_covariance, path_uncertainty, tcp_uncertainty

TCP = np.r_[30.0, -20.0, 250.0, 0.2, -0.1, 0.3]  # a grinding TCP off the reflector


@pytest.fixture(scope="module")
def calibration(robot):
    st = simulate_study(robot, seed=4, noise_mm=0.02, n_cal=40, n_val=10)
    return identify(st.cal, robot, method="lm", validation=st.val).calibration


def test_covariance_field_and_round_trip(calibration, tmp_path):
    cov = calibration.covariance
    k = len(cov["names"])
    assert cov["names"] == [n for n in calibration.identifiability["identified"]
                            if not n.startswith(("base_", "target"))]
    assert cov["units"] == ["rad" if n.startswith(("dtheta", "dalpha", "dbeta")) else "mm"
                            for n in cov["names"]]
    C = np.array(cov["matrix"])
    assert C.shape == (k, k) and np.allclose(C, C.T) and np.linalg.eigvalsh(C).min() > 0
    std = np.array(calibration.extra["parameters"]["std"])
    names = calibration.extra["parameters"]["names"]
    assert np.allclose(np.sqrt(np.diag(C)), [std[names.index(n)] for n in cov["names"]],
                       rtol=1e-12)
    p = tmp_path / "cal.json"
    calibration.save(p)
    back = load_calibration(p)
    assert back.covariance == cov
    assert back.to_json() == calibration.to_json()


def test_files_without_covariance_still_load(calibration, tmp_path):
    d = json.loads(calibration.to_json())
    del d["covariance"]
    c = Calibration.from_dict(d)
    assert c.covariance is None and dh_covariance(c) is None
    assert path_uncertainty(None, None, None, c) is None
    bad = dict(d, covariance={"names": ["dd1", "dd1"], "matrix": [[1.0, 0], [0, 1.0]]})
    with pytest.raises(InputError, match="distinct"):
        Calibration.from_dict(bad, "x.json")
    bad = dict(d, covariance={"names": ["dd1", "da2"], "matrix": [[1.0, 0.5], [0.0, 1.0]]})
    with pytest.raises(InputError, match="symmetric"):
        Calibration.from_dict(bad, "x.json")


def test_linear_propagation_matches_monte_carlo(robot, calibration):
    mask, C = dh_covariance(calibration)
    g = calibration.geometry(tool=TCP)
    q = robot.random_joints(25, np.random.default_rng(3), margin=0.05)
    u = tcp_uncertainty(robot, g, q, mask, C)
    rng = np.random.default_rng(11)
    draws = rng.multivariate_normal(np.zeros(len(C)), C, 1000)
    p0 = Chain(robot, g).fk(q)[:, :3, 3]
    x0 = g.vector()
    d = np.empty((1000, len(q), 3))
    for s, dx in enumerate(draws):  # one FK per parameter sample, batched over the poses
        x = x0.copy()
        x[mask] += dx
        d[s] = Chain(robot, Geometry.from_vector(x)).fk(q)[:, :3, 3] - p0
    mc = np.sqrt(np.mean(np.sum(d**2, axis=2), axis=0))
    assert np.allclose(u.sigma_mm, mc, rtol=0.1)
    ax = -Chain(robot, g).fk(q)[:, :3, 2]
    mc_n = np.sqrt(np.mean(np.einsum("snk,nk->sn", d, ax) ** 2, axis=0))
    assert np.allclose(u.normal_mm, mc_n, rtol=0.15)
    assert np.allclose(u.normal_mm**2 + u.tangential_mm**2, u.sigma_mm**2, rtol=1e-9)
    assert np.all(u.principal_mm <= u.sigma_mm + 1e-15)
    assert np.all(u.principal_mm**2 >= u.sigma_mm**2 / 3 - 1e-15)


def test_check_reports_uncertainty(robot, calibration, tmp_path):
    from ofpcomp.compensation import load_cell
    from ofpcomp.compensation import check_program
    from ofpcomp.reports import check_summary, write_check_report
    from ofpcomp.paths import ToolPath

    n = 40
    s = np.linspace(0.0, 1.0, n)
    P = np.column_stack([-25 + 4 * np.sin(5 * s), 2 * np.cos(3 * s), 10 + 160 * s])
    a = np.column_stack([-np.ones(n), 0.3 * np.sin(4 * s), 0.1 * np.cos(2 * s)])
    path = ToolPath(P, a / np.linalg.norm(a, axis=1, keepdims=True), name="LE")
    cell = load_cell()
    res = check_program(robot, path, cell, calibration)
    assert res.sigma_mm.shape == (n,) and np.all(res.sigma_mm > 0)
    s = check_summary(res)["uncertainty"]
    assert s["max_mm"] == pytest.approx(res.sigma_mm.max())
    assert s["p95_mm"] <= s["max_mm"] and s["mean_mm"] <= s["max_mm"]
    d = json.loads(calibration.to_json())
    del d["covariance"]
    plain = check_program(robot, path, cell, Calibration.from_dict(d))
    assert plain.sigma_mm is None and "uncertainty" not in check_summary(plain)
    assert np.array_equal(plain.deviation.norm, res.deviation.norm)
    files = write_check_report(tmp_path / "rep", res)
    assert "calibration uncertainty" in files.html.read_text()


def test_compensation_report_shows_uncertainty(robot, calibration, tmp_path):
    from ofpcomp.compensation import load_cell
    from ofpcomp.compensation import compensate_path
    from ofpcomp.reports import write_compensation_report
    from ofpcomp.paths import ToolPath

    n = 30
    s = np.linspace(0.0, 1.0, n)
    P = np.column_stack([-25 + 4 * np.sin(5 * s), 2 * np.cos(3 * s), 10 + 160 * s])
    path = ToolPath(P, np.tile([-1.0, 0.0, 0.0], (n, 1)), name="LE")
    job = compensate_path(robot, path, load_cell(), calibration)
    u = path_uncertainty(robot, job.identified, job.compensation.q, calibration, job.axes_base())
    files = write_compensation_report(tmp_path / "rep", job, uncertainty=u)
    doc = json.loads(files.summary.read_text())
    assert doc["uncertainty"]["max_mm"] == pytest.approx(u.sigma_mm.max())
    assert "calibration uncertainty" in files.html.read_text()


def _dense(J, C, S_extra=None, R=None, axes=None):
    """Per point ``J C J^T`` (+ S_extra, then R . R^T) of a dense (n, 3, k) Jacobian and the
    sigmas of it: the formulation the component-major propagation must equal."""
    S = np.einsum("nai,ij,nbj->nab", J, C, J)
    if S_extra is not None:
        S = S + S_extra
    if R is not None:
        S = R @ S @ R.T
    tr = np.trace(S, axis1=1, axis2=2)
    along = np.einsum("na,nab,nb->n", axes, S, axes)
    return S, np.sqrt(tr), np.sqrt(along), np.sqrt(np.maximum(tr - along, 0))


def _close_to_dense(u, S, sigma, normal, tang):
    assert np.allclose(u.sigma_mm, sigma, rtol=1e-12, atol=0)
    assert np.allclose(u.normal_mm, normal, rtol=1e-12, atol=1e-12 * sigma.max())
    assert np.allclose(u.tangential_mm, tang, rtol=1e-12, atol=1e-12 * sigma.max())
    assert np.allclose(u.covariance, S, rtol=0, atol=1e-13 * np.abs(S).max())
    assert np.array_equal(u.covariance, u.covariance.transpose(0, 2, 1))


def test_propagation_is_the_dense_product(robot, calibration):
    """tcp_uncertainty and chain_uncertainty (``S = C J`` as one product over a chunk, its
    entries summed row by row, component-major) equal the per-point dense ``J C J^T`` of the
    (n, 3, k) Jacobian to rounding: with a measured frame, a fitted tool, a workpiece fit and
    the base rotation."""
    from ofpcomp.base import xyzwpr_to_matrix
    from ofpcomp.calibration import chain_jacobian, chain_uncertainty, parameter_covariance

    rng = np.random.default_rng(5)
    q = robot.random_joints(40, rng, margin=0.05)
    axes = rng.normal(size=(40, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    g = calibration.geometry(tool=TCP)
    mask, C = dh_covariance(calibration)
    T, J = Chain(robot, g).param_jacobian(q, mask)
    _close_to_dense(tcp_uncertainty(robot, g, q, mask, C, axes), *_dense(J[:, :3], C, axes=axes))

    names, Cp = parameter_covariance(calibration)
    tool = {n: rng.normal(size=6) * 1e-3 for n in (names[0], names[-1])}
    calibration = dataclasses.replace(  # a tracker frame turned off the base: R not identity
        calibration, measurement_frame=np.r_[2500.0, -300.0, 400.0, 0.3, -0.2, 1.1])

    class Workpiece:  # a datum fit's per-point covariance (mm^2): grows with the distance
        def point_covariance(self, p):
            return 1e-6 * (np.eye(3) + 1e-6 * np.einsum("ni,nj->nij", p, p))

    u = chain_uncertainty(robot, calibration, g, q, frame_measured=True, tool_sensitivity=tool,
                          workpiece=Workpiece(), axes=axes)
    T, Jc = chain_jacobian(robot, calibration, g, q, names, True, tool)
    R = xyzwpr_to_matrix(calibration.measurement_frame)[:3, :3].T
    ref = _dense(Jc[:, :3], Cp, Workpiece().point_covariance(T[:, :3, 3]), R, axes)
    _close_to_dense(u, *ref)
    assert u.sigma_mm.min() > 0
