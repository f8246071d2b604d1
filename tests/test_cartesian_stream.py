"""The read-back proof of a Cartesian program in one streamed pass (issue 15, item 14: memory):
``read_back_cartesian`` - the controller's IK, the float32 step, the real path, the speeds and
the roundings chunk by chunk - against the whole-path computation it replaces, on the first
points of a blade path in the FANUC, KUKA and ABB cells."""

import dataclasses

import numpy as np
import pytest

import ofpcomp.base._chunks as chunking
from ofpcomp.model import Chain

from test_cartesian_cartcore import _as_read, _job


class _Rows:
    """A row-indexable stand-in for a lazy reader array: ``obj[rows]`` and ``len`` only (no
    whole-array conversion, which would fail)."""

    def __init__(self, a):
        self._a = a

    def __getitem__(self, rows):
        return self._a[rows]

    def __len__(self):
        return len(self._a)

    def __array__(self, *args, **kwargs):
        raise AssertionError("the whole array was asked for")


class _Offset:
    """A residual model of the test: a position offset smooth in the joints (mm)."""

    def offset(self, q):
        return 0.01 * np.sin(q[:, :3])


def _reference(job, read, feed):
    """The whole-path proof and roundings as the pipeline computed them before the stream:
    (J, J32, joint error, path, speed ratio, rounding, rounding32)."""
    from ofpcomp.compensation import float32_joints, program_frames, program_positions
    from ofpcomp.compensation._cartesian import speed_ratio
    from ofpcomp.compensation._deviation import deviation, fk_deviations
    robot = job.robot
    base_T_user, flange_T_tcp, _ = program_frames(read, job.cell.base_T_user,
                                                  job.cell.flange_T_tcp)
    J, res = program_positions(robot, read, base_T_user, flange_T_tcp)
    J32 = float32_joints(robot, read, base_T_user, flange_T_tcp, J, res)
    jerr = np.abs(J - job.controller_joints_deg).max(axis=1)
    q = robot.from_controller(np.deg2rad(J))
    T_real = job.fk_real(q)
    axes = job.axes_base()
    path = deviation(job.base_T_tcp, T_real, axes)
    p_prog = (Chain(robot).fk(q) @ flange_T_tcp)[:, :3, 3]
    ratio = speed_ratio(job, read, p_prog, T_real[:, :3, 3], feed)

    def to_model(J_deg):
        return robot.from_controller(np.deg2rad(np.asarray(J_deg, np.float64)))

    rounding = fk_deviations(Chain(robot, job.identified), [J, J32], job.compensation.q, axes,
                             to_model)
    return J, J32, jerr, path, ratio, *rounding


def _same(a, b):
    for f in ("vector", "norm", "normal", "tangential", "angle_deg"):
        assert np.array_equal(getattr(a, f), getattr(b, f)), f


@pytest.mark.parametrize("chunk", [10**9, 7])
@pytest.mark.parametrize("cell_name,kind", [(None, "plain"), ("kuka_kr120r2500pro", "plain"),
                                            ("abb_irb6640_185_280", "plain"),
                                            ("kuka_kr120r2500pro", "residual"),
                                            ("abb_irb6640_185_280", "joint rows")])
def test_streamed_proof_is_the_whole_path_proof(monkeypatch, cell_name, kind, chunk):
    """Joints, float32 joints, joint errors, real path and both roundings: the same bits as the
    whole-path computation, in one piece and in 7-point chunks (the identified poses at the
    joints read reused for the real path when that is the chain: ``plain``; not with a
    residual model). The speed ratio to 1e-12: its nominal TCP comes from the float32 step's
    poses at the IK's model joints, not from a forward pass at the joints in degrees (the same
    joints to the last bits of a degree round trip). ``joint rows``: a program with joint
    targets among its Cartesian ones (solved whole, then streamed)."""
    from ofpcomp.compensation import (cartesian_targets, program_speeds, prove_cartesian,
                                      read_back_cartesian)
    job = _job(cell_name)
    if kind == "residual":
        job = dataclasses.replace(job, residual=_Offset())
    feed = program_speeds(job.path, job.cell)
    read = _as_read(job, cartesian_targets(job, feed, job.cell.max_tcp_speed_mm_s))
    if kind == "joint rows":
        rows = [0, 9, 10, 23]
        read.cartesian[rows] = False
        read.joints_deg[rows] = np.round(job.controller_joints_deg[rows], 3)
        read.user_T_tcp[rows] = np.nan
        read.branch = np.where(read.cartesian, read.branch, -1)
    J, J32, jerr, path, ratio, r, r32 = _reference(job, read, feed)
    monkeypatch.setattr(chunking, "CHUNK_POINTS", chunk)
    proof, got_r, got_r32 = read_back_cartesian(job, read, feed)
    _, got_J32, other = prove_cartesian(job, read, feed, job.fk_real)
    for p in (proof, other):
        assert np.array_equal(p.joints_deg, J)
        assert np.array_equal(p.joint_error_deg, jerr)
        _same(p.path, path)
        assert np.array_equal(np.isnan(p.speed_ratio), np.isnan(ratio))
        np.testing.assert_allclose(p.speed_ratio, ratio, rtol=1e-12, atol=0)
    assert np.array_equal(got_J32, J32)
    _same(got_r, r)
    _same(got_r32, r32)
    assert np.isfinite(ratio).sum() > 10 and r32.norm.max() > 0


def test_streamed_proof_reads_the_poses_and_windows_by_rows_only(monkeypatch):
    """Poses and turn windows that can only be indexed by rows (a reader's lazy arrays): the
    same proof, every access a chunk of rows."""
    from ofpcomp.compensation import cartesian_targets, program_speeds, read_back_cartesian
    job = _job("kuka_kr120r2500pro")
    feed = program_speeds(job.path, job.cell)
    read = _as_read(job, cartesian_targets(job, feed, job.cell.max_tcp_speed_mm_s))
    monkeypatch.setattr(chunking, "CHUNK_POINTS", 7)
    want = read_back_cartesian(job, read, feed)
    read.user_T_tcp, read.joint_window_deg = _Rows(read.user_T_tcp), _Rows(read.joint_window_deg)
    got = read_back_cartesian(job, read, feed)
    assert np.array_equal(got[0].joints_deg, want[0].joints_deg)
    _same(got[1], want[1])
    _same(got[2], want[2])


def test_streamed_proof_names_every_refused_point(monkeypatch):
    """A refusal in the first chunk and one in a later chunk: both named, as the whole-path
    IK does."""
    from ofpcomp.base import SafetyError
    from ofpcomp.compensation import cartesian_targets, program_speeds, read_back_cartesian
    job = _job("kuka_kr120r2500pro", n=30)
    feed = program_speeds(job.path, job.cell)
    read = _as_read(job, cartesian_targets(job, feed, job.cell.max_tcp_speed_mm_s))
    read.joint_window_deg[3, 3] = [360.0, 720.0]   # turns of A4 that are not reachable
    read.joint_window_deg[25, 3] = [360.0, 720.0]
    monkeypatch.setattr(chunking, "CHUNK_POINTS", 7)
    with pytest.raises(SafetyError, match=r"refuses points 4, 26: the joints"):
        read_back_cartesian(job, read, feed)


def test_ik_config_takes_windows_by_rows():
    """ik_config of windows given as a row-indexable object: the bits of the array's."""
    from ofpcomp.model import branch_index, ik_config
    job = _job("abb_irb6640_185_280")
    q, robot = job.compensation.q, job.robot
    T = Chain(robot).fk(q)
    J = job.controller_joints_deg
    W = np.full((len(J), 6, 2), np.nan)
    W[:, 0] = np.stack([J[:, 0] - 10, J[:, 0] + 10], 1)
    a = ik_config(robot, T, branch_index(robot, q), W)
    b = ik_config(robot, T, branch_index(robot, q), _Rows(W))
    assert np.array_equal(a.joints_deg, b.joints_deg) and np.array_equal(a.code, b.code)
    assert a.ok.all()


@pytest.mark.parametrize("chunk", [10**9, 7])
@pytest.mark.parametrize("cell_name", [None, "kuka_kr120r2500pro", "abb_irb6640_185_280"])
def test_cartesian_targets_in_chunks_are_the_whole_path_targets(monkeypatch, cell_name, chunk):
    """The poses and branches from one forward pass per chunk (its link frames label the
    branches): the bits of the whole-path ``inv(base_T_user) @ FK(q) @ flange_T_tcp`` and
    ``branch_index``, and the speeds from them."""
    from ofpcomp.base import invert
    from ofpcomp.compensation import cartesian_targets, program_speeds
    from ofpcomp.compensation._cartesian import programmed_speeds
    from ofpcomp.model import branch_index
    job = _job(cell_name)
    robot, cell, q = job.robot, job.cell, job.compensation.q
    feed = program_speeds(job.path, cell)
    T = invert(cell.base_T_user)[None] @ Chain(robot).fk(q) @ cell.flange_T_tcp[None]
    monkeypatch.setattr(chunking, "CHUNK_POINTS", chunk)
    tg = cartesian_targets(job, feed, cell.max_tcp_speed_mm_s)
    assert np.array_equal(tg.user_T_tcp, T)
    assert np.array_equal(tg.branch, branch_index(robot, q)) and tg.branch.dtype == np.int64
    assert np.array_equal(tg.speed_mm_s, programmed_speeds(
        feed, T[:, :3, 3], job.base_T_tcp[:, :3, 3], job.path.is_rapid))


def test_streamed_speed_refusal_is_check_speeds(monkeypatch):
    """Moves off the feed in several chunks, some of them not judged: the streamed proof
    refuses with check_speed's message on the whole-path ratios (first point, count)."""
    from ofpcomp.base import SafetyError
    from ofpcomp.compensation import cartesian_targets, program_speeds, read_back_cartesian
    from ofpcomp.compensation._cartesian import check_speed
    job = _job("abb_irb6640_185_280")
    feed = program_speeds(job.path, job.cell)
    read = _as_read(job, cartesian_targets(job, feed, job.cell.max_tcp_speed_mm_s))
    read.speed = read.speed.copy()
    read.speed[[12, 13, 20, 33]] *= 1.03
    judged = np.ones(len(feed), bool)
    judged[12] = False
    ratio = _reference(job, read, feed)[4]
    ratio[~judged] = np.nan
    with pytest.raises(SafetyError) as want:
        check_speed(job, read, ratio, feed, judged)
    assert "point 14:" in str(want.value) and "3 segments" in str(want.value)
    monkeypatch.setattr(chunking, "CHUNK_POINTS", 7)
    with pytest.raises(SafetyError) as got:
        read_back_cartesian(job, read, feed, judged)
    assert str(got.value) == str(want.value)


@pytest.mark.parametrize("n", [40, 3 * 8192 + 5, 100003])
def test_tool_axes_by_chunks_are_the_whole_paths(n):
    """``CompensationJob.axes_base(s)`` of the proof's chunks (at most 8192 points, starting
    where the forward kinematics starts its own): the rows of the whole-path product to the
    bit, a ragged last chunk included."""
    from types import SimpleNamespace
    from ofpcomp.base import chunks, xyzwpr_to_matrix
    from ofpcomp.compensation import CompensationJob
    from ofpcomp.compensation._cartesian import PROOF_POINTS
    rng = np.random.default_rng(n)
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    job = SimpleNamespace(path=SimpleNamespace(axes=axes), cell=SimpleNamespace(
        base_T_user=xyzwpr_to_matrix(np.array([800.0, -150.0, 300.0, 3.0, -2.0, 25.0]),
                                     degrees=True)))
    whole = CompensationJob.axes_base(job)
    got = np.concatenate([CompensationJob.axes_base(job, s) for s in chunks(n, most=PROOF_POINTS)])
    assert np.array_equal(got, whole)
