"""The component-major compensation core (rows (3, 4, m), errors (6, m)) against the per-pose
(n, 4, 4) formulations it replaced - the same bytes - and against scipy's Rotation."""

import numpy as np
import pytest
from conftest import random_geometry
from scipy.spatial.transform import Rotation

import ofpcomp.base._chunks as chunking
from ofpcomp.base import (rotation_angle, rotation_angle_rows, rotation_error_rows, rotation_vector,
                          rotation_vector_error)
from ofpcomp.compensation import compensate_joints, load_cell, make_targets, path_ik
from ofpcomp.demo import edge_strip
from ofpcomp.model import ROT_SCALE_MM, Chain, Geometry, pose_error, pose_error_rows, refine


def per_pose_rotation_error(Rt, Ra):
    """The (n, 3, 3) formula: skew part by np.cross of the columns, trace by a (3, 3) sum."""
    v = 0.5 * np.cross(Ra, Rt, axis=-2).sum(axis=-1)
    c = 0.5 * ((Ra * Rt).sum(axis=(-1, -2)) - 1.0)
    s = np.linalg.norm(v, axis=-1)
    ang = np.arctan2(s, c)
    out = v * np.where(s > 1e-300, ang / np.where(s > 1e-300, s, 1.0), 1.0)[..., None]
    far = c < -0.9
    if np.any(far):
        out[far] = rotation_vector(np.einsum("...ij,...kj->...ik", Rt[far], Ra[far]))
    return out


def per_pose_angle(R_a, R_b):
    """The (n, 3, 3) formula: the product by einsum, its skew part and trace."""
    R = np.einsum("...ji,...jk->...ik", R_a, R_b)
    tr = R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2]
    sk = np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0],
                   R[..., 1, 0] - R[..., 0, 1]], axis=-1)
    return np.arctan2(0.5 * np.linalg.norm(sk, axis=-1), 0.5 * (tr - 1.0))


def per_pose_deviation(T_target, T_reached, axes):
    d = T_reached[:, :3, 3] - T_target[:, :3, 3]
    normal = np.einsum("ij,ij->i", d, axes)
    return (d, np.linalg.norm(d, axis=1), normal,
            np.linalg.norm(d - normal[:, None] * axes, axis=1),
            np.rad2deg(per_pose_angle(T_target[:, :3, :3], T_reached[:, :3, :3])))


def per_pose_error(Tt, Ta):
    e = np.empty(Ta.shape[:-2] + (6,))
    e[..., :3] = Tt[..., :3, 3] - Ta[..., :3, 3]
    e[..., 3:] = per_pose_rotation_error(Tt[..., :3, :3], Ta[..., :3, :3])
    return e


@pytest.fixture(scope="module")
def rotations():
    """Pairs (R_target, R_actual) at angles from 0 (exactly) through 1e-16 .. 1 rad to within
    1e-12 of a half turn, about random axes; the rotation vectors scipy gives them."""
    rng = np.random.default_rng(11)
    n = 600
    axis = rng.normal(size=(6 * n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    angle = np.concatenate([np.zeros(n), 10 ** rng.uniform(-16, -4, n), rng.uniform(0, 1, n),
                            rng.uniform(1, np.pi, n), rng.uniform(2.6, np.pi, n),
                            np.pi - 10 ** rng.uniform(-12, -2, n)])
    Ra = Rotation.random(6 * n, random_state=12)
    Rt = Rotation.from_rotvec(axis * angle[:, None]) * Ra
    return Rt.as_matrix(), Ra.as_matrix(), (Rt * Ra.inv()).as_rotvec(), angle


def test_rotation_error_rows_is_the_per_pose_formula_to_the_bit(rotations):
    Rt, Ra, _, _ = rotations
    ref = per_pose_rotation_error(Rt, Ra)
    rows = rotation_error_rows(np.ascontiguousarray(Rt.transpose(1, 2, 0)),
                               np.ascontiguousarray(Ra.transpose(1, 2, 0)))
    assert rows.tobytes() == np.ascontiguousarray(ref.T).tobytes()
    assert rotation_vector_error(Rt, Ra).tobytes() == ref.tobytes()
    # one pair, a broadcast target, extra leading dims
    assert rotation_vector_error(Rt[7], Ra[7]).tobytes() == ref[7].tobytes()
    near = Rotation.from_rotvec(np.full((5, 3), 1e-3)).as_matrix() @ Rt[3]
    assert np.array_equal(rotation_vector_error(Rt[3], near), per_pose_rotation_error(Rt[3], near))
    assert np.array_equal(rotation_vector_error(Rt.reshape(60, 60, 3, 3), Ra.reshape(60, 60, 3, 3)),
                          ref.reshape(60, 60, 3))


def test_rotation_angle_rows_is_the_einsum_formula_to_the_bit(rotations):
    Rt, Ra, v, angle = rotations
    ref = per_pose_angle(Ra, Rt)
    rows = rotation_angle_rows(np.ascontiguousarray(Ra.transpose(1, 2, 0)),
                               np.ascontiguousarray(Rt.transpose(1, 2, 0)))
    assert rows.tobytes() == ref.tobytes() and rotation_angle(Ra, Rt).tobytes() == ref.tobytes()
    T = np.zeros((len(Ra), 4, 4))
    T[:, :3, :3] = Ra  # a strided view, as callers pass T[:, :3, :3]
    assert rotation_angle(T[:, :3, :3], Rt).tobytes() == ref.tobytes()
    assert rotation_angle(Ra[5], Rt[:50]).tobytes() == per_pose_angle(Ra[5], Rt[:50]).tobytes()
    assert rotation_angle(Ra[5], Rt[5]) == per_pose_angle(Ra[5], Rt[5])
    assert np.abs(rows - np.linalg.norm(v, axis=1)).max() < 1e-13  # scipy's angle


def test_rotation_vector_error_is_scipys_rotvec_near_zero_and_near_a_half_turn(rotations):
    Rt, Ra, v, angle = rotations
    e = rotation_vector_error(Rt, Ra)
    err = np.abs(e - v).max(axis=1)
    # at a half turn +-axis are the same rotation: either sign is the rotation vector
    twin = np.where(angle > np.pi - 1e-6, np.abs(e + v).max(axis=1), np.inf)
    assert np.minimum(err, twin).max() < 1e-13
    assert not rotation_vector_error(Ra, Ra).any()  # the same rotation: exactly none


def test_pose_error_rows_is_the_per_pose_error_to_the_bit(robot, rng):
    chain = Chain(robot, random_geometry(rng))
    q = rng.uniform(-2, 2, (300, 6))
    Ta, Tt = chain.fk(q), chain.fk(q + rng.normal(0, 1e-3, q.shape))
    ref = per_pose_error(Tt, Ta)
    assert pose_error(Tt, Ta).tobytes() == ref.tobytes()
    rows = pose_error_rows(chain.fk(q + 0, component_major=True)[:, :, :0], Ta[:0, :3].transpose(1, 2, 0))
    assert rows.shape == (6, 0)
    rt, ra = (np.ascontiguousarray(T[:, :3].transpose(1, 2, 0)) for T in (Tt, Ta))
    assert pose_error_rows(rt, ra).tobytes() == np.ascontiguousarray(ref.T).tobytes()


def test_component_major_fk_and_jacobian_are_the_per_pose_ones(robot, rng):
    chain = Chain(robot, random_geometry(rng))
    q = rng.uniform(-2, 2, (500, 6))
    T, J = chain.joint_jacobian(q)
    E, Jr = chain.joint_jacobian(q, component_major=True)
    assert np.array_equal(E.transpose(2, 0, 1), T[:, :3]) and np.array_equal(Jr, J)
    assert np.array_equal(chain.fk(q, component_major=True).transpose(2, 0, 1), T[:, :3])
    # the Jacobian of np.cross on the per-pose frames
    _, fr = chain.frames(q, ("z", "o"))
    lin = np.cross(fr["z"], T[:, :3, 3].T[None] - fr["o"], axis=1).transpose(2, 1, 0)
    assert np.array_equal(J[:, :3], lin) and np.array_equal(J[:, 3:], fr["z"].transpose(2, 1, 0))


def per_pose_chord_newton(robot, chain, T_t, q0, g, tol_mm=1e-9, tol_rad=1e-9 * np.pi / 180,
                          steps=6):
    """The chord Newton of one chunk as written per pose before (gathers by index at every
    step, (n, 4, 4) poses, (n, 6) errors)."""
    T, J = chain.joint_jacobian(q0)
    T_seed, T_last = T, T.copy()
    Jinv = np.linalg.inv(J)
    q = np.array(q0, float)
    n = len(q)
    it, pe, re = np.zeros(n, int), np.full(n, np.inf), np.full(n, np.inf)
    active, cost = np.arange(n), np.full(n, np.inf)
    for k in range(steps + 1):
        if k:
            T = chain.fk(q[active])
            T_last[active] = T
        e = per_pose_error(T_t[active], T)
        p_err, r_err = np.linalg.norm(e[:, :3], axis=1), np.linalg.norm(e[:, 3:], axis=1)
        pe[active], re[active] = p_err, r_err
        c = p_err + ROT_SCALE_MM * r_err
        worse = ~(c < 0.5 * cost[active])
        if k and worse.any():
            q[active[worse]] = q0[active[worse]]
            T_last[active[worse]] = T_seed[active[worse]]
        cost[active] = c
        go_on = ~((p_err <= tol_mm) & (r_err <= tol_rad)) & ~(worse & (k > 0))
        if k == steps or not go_on.any():
            break
        active, e = active[go_on], e[go_on]
        q[active] += np.einsum("nij,nj->ni", Jinv[active], e)
        it[active] += 1
    todo = np.flatnonzero(~((pe <= tol_mm) & (re <= tol_rad)))
    if len(todo):
        res = refine(robot, T_t[todo], q[todo], g, tol_mm=tol_mm, tol_rad=tol_rad)
        q[todo], pe[todo], re[todo] = res.q, res.position_error, res.rotation_error
        it[todo] += res.iterations
        T_last[todo] = chain.fk(q[todo])
    return q, pe, re, it, T_seed, T_last


@pytest.mark.parametrize("far_seeds", [False, True])
def test_chord_newton_is_the_per_pose_one_to_the_bit(robot, monkeypatch, far_seeds):
    """Points stepping together (no gathers), then leaving the chord steps at different steps
    and, with far seeds, going on to refine(): the same bytes, in chunks too."""
    rng = np.random.default_rng(4)
    cell = load_cell()
    g = Geometry(random_geometry(rng, frames=False).dh, tool=cell.utool_geometry_rad)
    T = make_targets(edge_strip(120, name="CM"), cell)
    seed = path_ik(robot, T, cell).q
    if far_seeds:
        seed = seed.copy()
        seed[::7] += 0.3  # the frozen Jacobian cannot contract from here: refine()
        seed[3::11] += 0.02  # one more chord step than the rest
    q, pe, re, it, T_seed, T_last = per_pose_chord_newton(robot, Chain(robot, g), T, seed, g)
    assert len(set(it.tolist())) > 1 and far_seeds == (it.max() > 6)  # refine() with far seeds
    axes = -T[:, :3, 2]
    for size in (None, 50):
        if size:
            monkeypatch.setattr(chunking, "CHUNK_POINTS", size)
            cut = [slice(s, min(s + size, len(T))) for s in range(0, len(T), size)]
            parts = [per_pose_chord_newton(robot, Chain(robot, g), T[sl], seed[sl], g) for sl in cut]
            q, pe, re, it, T_seed, T_last = (np.concatenate(x) for x in zip(*parts))
        comp = compensate_joints(robot, T, seed, g, axes=axes)
        assert comp.q.tobytes() == q.tobytes() and comp.iterations.tobytes() == it.tobytes()
        assert comp.position_residual.tobytes() == pe.tobytes()
        assert comp.rotation_residual.tobytes() == re.tobytes()
        for dev, Tr in zip(comp.deviations, (T_seed, T_last)):
            got = (dev.vector, dev.norm, dev.normal, dev.tangential, dev.angle_deg)
            for a, b in zip(got, per_pose_deviation(T, Tr, axes)):
                assert a.tobytes() == np.ascontiguousarray(b).tobytes()
