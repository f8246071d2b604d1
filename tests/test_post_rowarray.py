"""The compact Cartesian arrays of the KRL and RAPID posts (``post._program.RowArray``): a long
program's poses (n, 4, 4) and joint windows (n, 6, 2) are kept as the numbers of its targets and
made by rows; every row, every index form and the whole array are bit for bit what the whole
arrays of before gave (the read poses, windows and written poses computed here the old way)."""

from __future__ import annotations

import numpy as np
import pytest

from ofpcomp.base import chunks as base_chunks
from ofpcomp.post import read_program, write_program
from ofpcomp.post import _program
from ofpcomp.post._abb_rapid import MM_DECIMALS, QUAT_DECIMALS
from ofpcomp.post._cartesian import (abb_quadrant_windows, abb_quadrants, kuka_turn,
    kuka_turn_windows, pose_from_parts, pose_to_abc, abc_to_pose, quaternion_to_rotation,
    rotation_to_quaternion)
from ofpcomp.post._common import fixed_values
from ofpcomp.post._program import RowArray

from test_post_fast_krlrapid import _cartesian_spec


def _double(v):
    return np.stack([v, 2 * v], axis=-1)


def _small_chunks(monkeypatch, size=7):
    monkeypatch.setattr(_program, "chunks", lambda n, *a, **k: base_chunks(n, size))


def test_row_array_indexing_is_the_whole_arrays(monkeypatch):
    _small_chunks(monkeypatch)
    v = np.random.default_rng(1).normal(size=(30, 3))
    a, whole = RowArray(_double, [v], (3, 2)), _double(v)
    assert len(a) == 30 and a.shape == (30, 3, 2) and a.ndim == 3 and a.nbytes == v.nbytes
    mask = v[:, 0] > 0
    for key in (0, -1, 29, slice(None), slice(3, 17), slice(None, None, 4), mask,
                np.array([5, 2, 2, 29]), [0, 3], (4, 1), (slice(2, 9), 0, 1), (mask, ..., 0),
                (Ellipsis, 0), ..., (np.array([1, 2]), slice(None), 1)):
        got = a[key]
        assert np.array_equal(got, whole[key]) and got.dtype == np.float64, key
    assert np.array_equal(np.asarray(a), whole) and np.array_equal(np.array(list(a)), whole)
    assert np.asarray(a, dtype=np.float32).dtype == np.float32
    with pytest.raises(IndexError):
        a[30]
    a[2, 1] = [7.0, 8.0]           # assigning makes the whole array, kept from then on
    whole[2, 1] = [7.0, 8.0]
    assert np.array_equal(a[2], whole[2]) and np.array_equal(np.asarray(a), whole)
    assert a.nbytes == whole.nbytes


def test_row_array_joined_keeps_rows_and_refuses_other_makes():
    v = np.arange(12.0).reshape(4, 3)
    a, b = RowArray(_double, [v[:3]], (3, 2)), RowArray(_double, [v[3:]], (3, 2))
    assert np.array_equal(np.asarray(a.joined([b])), _double(v))
    assert a.joined([]) is a
    assert a.joined([RowArray(lambda x: _double(x), [v[3:]], (3, 2))]) is None


@pytest.mark.parametrize("fmt", ["kuka-krl", "abb-rapid"])
def test_cartesian_program_arrays_are_the_old_whole_arrays(tmp_path, monkeypatch, fmt):
    """Written and read back (split into modules): compact, and bit for bit the old arrays."""
    _small_chunks(monkeypatch, 5)
    J, spec = _cartesian_spec(40, np.random.default_rng(3), max_lines=30)
    w = write_program(fmt, J, spec, tmp_path / ("p.src" if fmt == "kuka-krl" else "p.mod"))
    r = read_program(w.paths[0])
    assert len(w.paths) > 3
    T = spec.user_T_tcp
    if fmt == "kuka-krl":
        abc = pose_to_abc(T)
        written = np.column_stack([fixed_values(abc[:, :3], 4), fixed_values(abc[:, 3:], 5)])
        old_written = abc_to_pose(written)
        window = kuka_turn_windows(kuka_turn(J))
        # the reader's poses: R = Rz(A) Ry(B) Rx(C) of the values read, one row at a time
        old_read = np.stack([_program_kuka_pose(row) for row in written])
    else:
        xyz = fixed_values(T[:, :3, 3], MM_DECIMALS)
        quat = fixed_values(rotation_to_quaternion(T[:, :3, :3]), QUAT_DECIMALS)
        old_written = pose_from_parts(xyz, quaternion_to_rotation(quat))
        window = abb_quadrant_windows(abb_quadrants(J))
        old_read = np.stack([_program_abb_pose(np.r_[p, q]) for p, q in zip(xyz, quat)])
    for prog, poses in ((w, old_written), (r, old_read)):
        assert isinstance(prog.user_T_tcp, RowArray) and isinstance(prog.joint_window_deg,
                                                                     RowArray)
        assert np.array_equal(np.asarray(prog.user_T_tcp), poses)
        assert np.array_equal(prog.user_T_tcp[7:23], poses[7:23])
        assert np.array_equal(np.asarray(prog.joint_window_deg), window, equal_nan=True)
        assert prog.user_T_tcp.nbytes <= len(J) * 7 * 8
        assert prog.joint_window_deg.nbytes <= len(J) * 3 * 2
    assert np.array_equal(np.asarray(r.user_T_tcp), np.asarray(w.user_T_tcp))
    # every point Cartesian: the joints read are a NaN broadcast, no (n, 6) array held
    assert r.joints_deg.shape == (40, 6) and np.isnan(r.joints_deg).all()
    assert r.joints_deg.strides == (0, 0)
    # the float32 joints of a Cartesian program (its read-back does not use them): by rows
    assert isinstance(w.joints_float32_deg, RowArray)
    assert np.array_equal(np.asarray(w.joints_float32_deg),
                          J.astype(np.float32).astype(np.float64))


def _program_kuka_pose(v):
    from ofpcomp.post._kuka_krl import _frame_matrices
    return _frame_matrices(v)[0]


def _program_abb_pose(v):
    from ofpcomp.post._abb_rapid_reader import _quaternion_poses
    return _quaternion_poses(v)[0]


def test_joint_program_keeps_whole_arrays(tmp_path):
    J = np.random.default_rng(2).uniform(-170, 170, (9, 6))
    for fmt, name in (("kuka-krl", "j.src"), ("abb-rapid", "j.mod")):
        from ofpcomp.post import ProgramSpec
        w = write_program(fmt, J, ProgramSpec(name="j"), tmp_path / name)
        r = read_program(w.paths[0])
        assert isinstance(w.joints_float32_deg, np.ndarray) and r.user_T_tcp is None
        assert r.joints_deg.flags.writeable
