"""FK against an independent product of elementary matrices; Jacobians against finite differences."""

import numpy as np
import pytest

from conftest import random_geometry
from ofpcomp.model import Chain, fk, pose_error
from ofpcomp.model import N_FULL, Geometry
from ofpcomp.base import rot_x, rot_y, rot_z, trans, xyzwpr_to_matrix


def fk_reference(robot, q, g: Geometry):
    """Straight product of elementary matrices, one pose at a time (paper Eq. 1 and 2)."""
    table = robot.dh + g.dh
    out = []
    for qi in q:
        T = xyzwpr_to_matrix(g.base)
        for i in range(6):
            T = (T @ rot_z(qi[i] + table[0, i]) @ trans(z=table[1, i]) @ trans(x=table[2, i])
                 @ rot_x(table[3, i]) @ rot_y(table[4, i]))
        out.append(T @ robot.flange @ xyzwpr_to_matrix(g.tool))
    return np.array(out)


def test_nominal_flange_at_zero(robot):
    T = fk(robot, np.zeros(6))[0]
    np.testing.assert_allclose(T[:3, 3], [1341.0, 0.0, 1040.0], atol=1e-9)
    np.testing.assert_allclose(T[:3, 2], [1.0, 0.0, 0.0], atol=1e-12)


@pytest.mark.parametrize("frames", [False, True])
def test_fk_matches_elementary_product(robot, rng, frames):
    g = random_geometry(rng, frames)
    assert np.all(g.dh[4] != 0)  # beta != 0 on every link, not only the Hayati one
    q = rng.uniform(-np.pi, np.pi, (200, 6))
    np.testing.assert_allclose(fk(robot, q, g), fk_reference(robot, q, g), rtol=0, atol=1e-9)


def test_fk_chunk_boundaries(robot, rng, monkeypatch):
    import ofpcomp.model._kinematics as k

    g = random_geometry(rng)
    q = rng.uniform(-3, 3, (1000, 6))
    whole = fk(robot, q, g)
    monkeypatch.setattr(k, "CHUNK", 37)
    np.testing.assert_allclose(fk(robot, q, g), whole, rtol=0, atol=1e-11)


def _fd_pose(f, x0, h):
    """Central differences of a pose-valued function, in [dp; dphi] form."""
    T0 = f(x0)
    cols = []
    for k in range(len(x0)):
        e = np.zeros_like(x0)
        e[k] = h
        Tp, Tm = f(x0 + e), f(x0 - e)
        dp = (Tp[:, :3, 3] - Tm[:, :3, 3]) / (2 * h)
        dR = (Tp[:, :3, :3] - Tm[:, :3, :3]) / (2 * h)
        W = dR @ np.swapaxes(T0[:, :3, :3], 1, 2)  # skew(dphi)
        dphi = np.stack([W[:, 2, 1], W[:, 0, 2], W[:, 1, 0]], axis=1)
        cols.append(np.concatenate([dp, dphi], axis=1))
    return np.stack(cols, axis=2)


def test_joint_jacobian_finite_differences(robot, rng):
    chain = Chain(robot, random_geometry(rng))
    q = rng.uniform(-3, 3, (20, 6))
    T, J = chain.joint_jacobian(q)
    np.testing.assert_allclose(T, chain.fk(q), atol=1e-12)
    Jfd = np.concatenate([_fd_pose(lambda x: chain.fk(x[None]), qq, 1e-6) for qq in q], axis=0)
    np.testing.assert_allclose(J[:, :3], Jfd[:, :3], atol=1e-5, rtol=1e-7)
    np.testing.assert_allclose(J[:, 3:], Jfd[:, 3:], atol=1e-8)


def test_param_jacobian_finite_differences(robot, rng):
    g = random_geometry(rng)
    q = rng.uniform(-3, 3, (10, 6))
    _, J = Chain(robot, g).param_jacobian(q)
    assert J.shape == (10, 6, N_FULL)
    x0 = g.vector()
    Jfd = _fd_pose(lambda x: Chain(robot, Geometry.from_vector(x)).fk(q), x0, 1e-6)
    np.testing.assert_allclose(J[:, :3], Jfd[:, :3], atol=1e-5, rtol=1e-7)
    np.testing.assert_allclose(J[:, 3:], Jfd[:, 3:], atol=1e-8)


def test_param_jacobian_mask_selects_columns(robot, rng):
    chain = Chain(robot, random_geometry(rng))
    q = rng.uniform(-3, 3, (5, 6))
    mask = np.zeros(N_FULL, bool)
    mask[[0, 7, 25, 33, 40]] = True
    full = chain.param_jacobian(q)[1]
    np.testing.assert_array_equal(chain.param_jacobian(q, mask)[1], full[:, :, mask])
    for _ in range(6):  # only the asked columns are computed: each the bits of the full one's
        mask = rng.random(N_FULL) < 0.4
        assert chain.param_jacobian(q, mask)[1].tobytes() == \
            np.ascontiguousarray(full[:, :, mask]).tobytes()


def test_pose_error_is_zero_on_identity_and_exact_for_rotation(robot, rng):
    T = fk(robot, rng.uniform(-2, 2, (4, 6)))
    np.testing.assert_allclose(pose_error(T, T), 0, atol=1e-12)
    R = xyzwpr_to_matrix(np.array([0, 0, 0, 0.1, 0, 0]))
    e = pose_error(R[None] @ T[:1], T[:1])  # rotation about world x by 0.1 (about the origin)
    np.testing.assert_allclose(e[0, 3:], [0.1, 0, 0], atol=1e-12)


def test_rotation_vector_error_matches_scipy():
    from scipy.spatial.transform import Rotation

    from ofpcomp.base import rotation_vector_error

    rng = np.random.default_rng(0)
    A = Rotation.random(2000, random_state=1).as_matrix()
    v = rng.normal(size=(2000, 3))
    v *= rng.uniform(0, np.pi - 1e-6, (2000, 1)) / np.linalg.norm(v, axis=1, keepdims=True)
    B = Rotation.from_rotvec(v).as_matrix() @ A
    np.testing.assert_allclose(rotation_vector_error(B, A), v, atol=1e-9)
