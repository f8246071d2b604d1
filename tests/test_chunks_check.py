"""The rest of a long job in chunks (issue 15, item 14): the check of a program, the TCP
uncertainty with a covariance, the observability check and the compliant model give the same
bytes chunk by chunk as the whole path at once. Small chunks put many chunk boundaries into
short paths (as in tests/test_chunks.py): 42 points, so the stages that take a sixth of a chunk
(``chunks(share=6)``: the uncertainty's Jacobian, the compliance's link frames) get 7 (a 1-point
chunk is a matrix-vector product, which BLAS rounds differently from a column of a matrix
product - as a 1-point chunk of the forward kinematics' own streaming does, whole or not)."""

import json
from types import SimpleNamespace

import numpy as np
import pytest

import ofpcomp.base._chunks as chunking
from ofpcomp.calibration import (Calibration, chain_uncertainty, observer, path_uncertainty,
                                 unobservable)
from ofpcomp.compensation import (check_program, compensate_path, fk_deviation, load_cell,
                                  program_spec, write_checked_program)
from ofpcomp.demo import edge_strip
from ofpcomp.identify import identify
from ofpcomp.measurements import paper_truth, simulate_study
from ofpcomp.model import Geometry, JointCompliance, mass_model
from ofpcomp.paths import FEED, RAPID, ToolPath

SMALL = 42
WHOLE = 10**9


def _same(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


@pytest.fixture(scope="module")
def calibration(robot):
    """A calibration with a covariance, a fitted tracker frame (dtheta1/dd1 fixed: the
    observability check has work to do) and a joint-compliance block."""
    st = simulate_study(robot, seed=4, noise_mm=0.02, n_cal=40, n_val=5, frame_unknown=True)
    cal = identify(st.cal, robot, method="lm", fit_frame=True).calibration
    jc = JointCompliance.from_stiffness([1e7, 5e6, 2e6, 2e6], mass_model(robot))
    return Calibration.from_dict({**json.loads(cal.to_json()), "compliance": jc.to_dict()})


def _hazardous_path(n=130):
    """An edge strip with a RAPID link and a sudden swing of the tool axis into point 84 (a
    chunk start: a jump on a feed move), points on both sides of chunk boundaries."""
    p = edge_strip(n)
    axes = p.axes.copy()
    axes[84:] = axes[84:] * [1, -1, 1] + [0, 0, 0.8]
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    kind = np.full(n, FEED)
    kind[12] = RAPID
    return ToolPath(p.positions, axes, kind=kind, name="HAZ")


def _uncertainty_same(a, b):
    for f in ("sigma_mm", "normal_mm", "tangential_mm", "covariance_upper", "principal_mm",
              "principal_axis", "covariance"):
        assert _same(getattr(a, f), getattr(b, f)), f
    assert a.components == b.components and a.leaves_out == b.leaves_out


@pytest.mark.parametrize("fmt,suffix", [("fanuc-ls", ".ls"), ("csv", ".csv"), (None, None)])
def test_check_in_chunks_is_the_whole_check(robot, calibration, monkeypatch, tmp_path, fmt,
                                            suffix):
    """A program with a jump (written anyway), or the nominal program, checked through the
    compliant model with the covariance: every figure, issue and uncertainty the same."""
    cell, path = load_cell(), _hazardous_path()
    program = None
    if fmt is not None:
        job = compensate_path(robot, path, cell, Geometry(paper_truth().dh))
        program = tmp_path / f"HAZ{suffix}"
        write_checked_program(job, fmt, program, spec=program_spec(job, name="haz"),
                              allow=True)
    results = []
    for size in (WHOLE, SMALL):
        monkeypatch.setattr(chunking, "CHUNK_POINTS", size)
        results.append(check_program(robot, path, cell, calibration, program,
                                     accept_unobservable=True))
    a, b = results
    assert a.compliance is not None  # the compliant model is what is chunked here
    for f in ("vector", "norm", "normal", "tangential", "angle_deg"):
        assert _same(getattr(a.deviation, f), getattr(b.deviation, f)), f
    for f in ("axis_tilt_deg", "q", "user_T_target", "user_T_reached", "base_T_target"):
        assert _same(getattr(a, f), getattr(b, f)), f
    assert _same(a.target_positions(), a.user_T_target[:, :3, 3])
    kinds = [(i.kind, i.indices.tolist(), i.message) for i in a.issues]
    assert kinds == [(i.kind, i.indices.tolist(), i.message) for i in b.issues]
    assert any(k == "jump" for k, _, _ in kinds) and a.blocking  # the check still fails it
    assert a.warnings == b.warnings
    _uncertainty_same(a.uncertainty, b.uncertainty)


def test_uncertainty_and_observability_in_chunks(robot, calibration, monkeypatch):
    """chain_uncertainty with a measured workpiece and tool, path_uncertainty and the
    observability check: chunked the same as whole."""
    rng = np.random.default_rng(7)
    q = robot.random_joints(130, rng, margin=0.1)
    axes = rng.normal(size=(130, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    g = calibration.geometry(tool=load_cell().utool_geometry_rad)
    tool = {n: rng.normal(size=6) * 1e-3 for n in ("base_x", "dd2")}

    class Workpiece:  # a datum fit's per-point covariance (mm^2): grows with the distance
        def point_covariance(self, p):
            return 1e-6 * (np.eye(3) + 1e-6 * np.einsum("ni,nj->nij", p, p))

    runs = []
    for size in (WHOLE, SMALL):
        monkeypatch.setattr(chunking, "CHUNK_POINTS", size)
        runs.append((chain_uncertainty(robot, calibration, g, q, frame_measured=True,
                                       tool_sensitivity=tool, workpiece=Workpiece(), axes=axes,
                                       leaves_out=["x"]),
                     path_uncertainty(robot, g, q, calibration, axes),
                     path_uncertainty(robot, g, q, calibration),
                     unobservable(robot, calibration, g, q, frame_measured=False,
                                  tool_sensitivity=None)))
    (a1, a2, a3, ao), (b1, b2, b3, bo) = runs
    for a, b in ((a1, b1), (a2, b2), (a3, b3)):
        _uncertainty_same(a, b)
    assert set(a1.components) == {"parameters", "workpiece"}
    assert ao == bo and ao[0]  # the fitted frame's gauges: blocking without measured frames
    assert {u.name for u in ao[0]} >= {"dtheta1", "dd1"}


def test_compliance_in_chunks(robot, monkeypatch):
    jc = JointCompliance.from_stiffness([1e7, 5e6, 2e6, 2e6], mass_model(robot))
    q = robot.random_joints(130, np.random.default_rng(2), margin=0.05)
    out = []
    for size in (WHOLE, SMALL):
        monkeypatch.setattr(chunking, "CHUNK_POINTS", size)
        out.append(jc.loaded(robot, q))
    assert _same(*out) and np.abs(out[0] - q).max() > 1e-6  # a sag, the same bytes


def test_compliant_compensation_with_covariance_in_chunks(robot, calibration, monkeypatch):
    """compensate_path through the compliant model (unload's fixed point, the residuals
    re-measured chunk by chunk) with the uncertainty: the same bytes."""
    jobs = []
    for size in (WHOLE, SMALL):
        monkeypatch.setattr(chunking, "CHUNK_POINTS", size)
        jobs.append(compensate_path(robot, edge_strip(130), load_cell(), calibration,
                                    accept_unobservable=True))
    a, b = jobs
    assert a.compliance is not None and a.uncertainty is not None
    for f in ("q", "position_residual", "rotation_residual", "iterations"):
        assert _same(getattr(a.compensation, f), getattr(b.compensation, f)), f
    for d in ("uncompensated", "compensated"):
        for f in ("vector", "norm", "normal", "tangential", "angle_deg"):
            assert _same(getattr(getattr(a, d), f), getattr(getattr(b, d), f)), (d, f)
    _uncertainty_same(a.uncertainty, b.uncertainty)
    assert a.compensated.norm.max() < 1e-6  # the sag compensated
    # the deviation after comes from the re-measured compliant poses: the bytes of its own pass
    real = SimpleNamespace(fk=a.fk_real)  # the identified compliant robot
    alone = fk_deviation(real, a.compensation.q, a.base_T_tcp, a.axes_base())
    for f in ("vector", "norm", "normal", "tangential", "angle_deg"):
        assert _same(getattr(alone, f), getattr(a.compensated, f)), f


def test_observability_from_the_uncertainty_pass(robot, calibration, monkeypatch):
    """The observer fed by chain_uncertainty's own Jacobian pass (compensate's and check's one
    pass) gives what unobservable's separate pass gives, and the uncertainty is unchanged."""
    monkeypatch.setattr(chunking, "CHUNK_POINTS", SMALL)
    q = robot.random_joints(30, np.random.default_rng(3), margin=0.1)
    g = calibration.geometry(tool=load_cell().utool_geometry_rad)
    obs = observer(robot, calibration)
    unc = chain_uncertainty(robot, calibration, g, q, observe=obs)
    alone = unobservable(robot, calibration, g, q, frame_measured=False, tool_sensitivity=None)
    assert obs.result() == alone and alone[0]  # the fitted frame's gauges: blocking
    _uncertainty_same(unc, chain_uncertainty(robot, calibration, g, q))
