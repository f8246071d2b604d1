"""Rigid transforms and the pose conventions of files.

Conventions (see docs/conventions.md):

* A pose ``a_T_b`` is a (4, 4) homogeneous matrix that maps coordinates in frame ``b`` to frame
  ``a``; batches are (n, 4, 4).
* ``xyzwpr`` is FANUC's fixed-axis convention: x, y, z in mm, then w, p, r with
  ``R = Rz(r) @ Ry(p) @ Rx(w)`` (scipy's ``Rotation.from_euler("xyz", [w, p, r])``, extrinsic
  x-y-z). Files and users see degrees; functions here take radians unless the name says
  ``_deg``.

The conversions are written out in numpy (closed forms; tests/test_transforms.py holds them to
scipy's ``Rotation``): importing scipy.spatial costs about half a second of start-up, and every
command reads a pose.
"""

from __future__ import annotations

import numpy as np


def xyzwpr_to_matrix(xyzwpr: np.ndarray, degrees: bool = False) -> np.ndarray:
    """Poses from ``x, y, z, w, p, r``.

    Parameters
    ----------
    xyzwpr
        (6,) or (n, 6) float; mm and radians (or degrees with ``degrees=True``).

    Returns
    -------
    (4, 4) or (n, 4, 4) float
    """
    v = np.asarray(xyzwpr, dtype=float)
    single = v.ndim == 1
    v = np.atleast_2d(v)
    if v.shape[-1] != 6:
        raise ValueError(f"xyzwpr needs 6 values per pose, got shape {v.shape}")
    T = np.zeros((len(v), 4, 4))
    T[:, :3, :3] = wpr_to_rotation(np.deg2rad(v[:, 3:]) if degrees else v[:, 3:])
    T[:, :3, 3] = v[:, :3]
    T[:, 3, 3] = 1.0
    return T[0] if single else T


def wpr_to_rotation(wpr: np.ndarray) -> np.ndarray:
    """``R = Rz(r) @ Ry(p) @ Rx(w)``: (..., 3) w, p, r in radians -> (..., 3, 3).

    The one implementation of the convention (scipy's extrinsic ``"xyz"`` Euler angles), written
    out: identification evaluates it for every member of a population at every generation.
    """
    w, p, r = np.moveaxis(np.asarray(wpr, float), -1, 0)
    cw, sw, cp, sp, cr, sr = np.cos(w), np.sin(w), np.cos(p), np.sin(p), np.cos(r), np.sin(r)
    R = np.empty(np.shape(w) + (3, 3))
    R[..., 0, 0] = cr * cp
    R[..., 0, 1] = cr * sp * sw - sr * cw
    R[..., 0, 2] = cr * sp * cw + sr * sw
    R[..., 1, 0] = sr * cp
    R[..., 1, 1] = sr * sp * sw + cr * cw
    R[..., 1, 2] = sr * sp * cw - cr * sw
    R[..., 2, 0] = -sp
    R[..., 2, 1] = cp * sw
    R[..., 2, 2] = cp * cw
    return R


def matrix_to_xyzwpr(T: np.ndarray, degrees: bool = False) -> np.ndarray:
    """``x, y, z, w, p, r`` of poses (inverse of :func:`xyzwpr_to_matrix`).

    Parameters
    ----------
    T
        (4, 4) or (n, 4, 4) float.

    Returns
    -------
    (6,) or (n, 6) float; w and r in (-180, 180], p in [-90, 90].
    """
    T = np.asarray(T, dtype=float)
    single = T.ndim == 2
    T = T.reshape(-1, 4, 4)
    out = np.empty((len(T), 6))
    out[:, :3] = T[:, :3, 3]
    wpr = _matrix_wpr(T[:, :3, :3])
    out[:, 3:] = np.rad2deg(wpr) if degrees else wpr
    return out[0] if single else out


#: below this ``cos(p)`` the pose is taken as gimbal-locked (p = +-90 deg): r = 0, as scipy does
GIMBAL_COS = 1e-12


def _matrix_wpr(R: np.ndarray) -> np.ndarray:
    """(n, 3, 3) -> (n, 3) w, p, r (rad) of ``R = Rz(r) Ry(p) Rx(w)``; w, r in (-pi, pi],
    p in [-pi/2, pi/2].

    p from the first column; r from it too, and w from ``Rz(-r) R = Ry(p) Rx(w)``, whose (1, 1)
    and (1, 2) entries are ``cos w`` and ``-sin w`` whatever p: well conditioned up to gimbal lock,
    where r is set to 0 and w takes the whole turn about the common axis.
    """
    cp = np.hypot(R[:, 0, 0], R[:, 1, 0])
    p = np.arctan2(-R[:, 2, 0], cp)
    r = np.where(cp < GIMBAL_COS, 0.0, np.arctan2(R[:, 1, 0], R[:, 0, 0]))
    cr, sr = np.cos(r), np.sin(r)
    w = np.arctan2(sr * R[:, 0, 2] - cr * R[:, 1, 2], cr * R[:, 1, 1] - sr * R[:, 0, 1])
    return np.column_stack([w, p, r])


def rotation_vector(R: np.ndarray) -> np.ndarray:
    """Rotation vectors (axis * angle, rad) of rotation matrices, (..., 3, 3) -> (..., 3).

    Through the unit quaternion by Shepperd's method (the largest of ``1 + trace`` and the three
    ``1 + 2 R_ii - trace`` picks the stable formula), so it holds up to a half turn.
    """
    R = np.asarray(R, dtype=float)
    shape = R.shape[:-2]
    R = R.reshape(-1, 3, 3)
    n = len(R)
    d = np.stack([R[:, 0, 0], R[:, 1, 1], R[:, 2, 2]], axis=1)
    tr = d.sum(axis=1)
    pick = np.argmax(np.column_stack([d, tr]), axis=1)
    q = np.empty((n, 4))  # x, y, z, w
    on_trace = pick == 3
    Rt = R[on_trace]
    q[on_trace] = np.column_stack([Rt[:, 2, 1] - Rt[:, 1, 2], Rt[:, 0, 2] - Rt[:, 2, 0],
                                   Rt[:, 1, 0] - Rt[:, 0, 1], 1.0 + tr[on_trace]])
    rows = np.flatnonzero(~on_trace)
    i = pick[rows]
    j, k = (i + 1) % 3, (i + 2) % 3
    Rd = R[rows]
    a = np.arange(len(rows))
    qd = np.empty((len(rows), 4))
    qd[a, i] = 1.0 - tr[rows] + 2.0 * Rd[a, i, i]
    qd[a, j] = Rd[a, j, i] + Rd[a, i, j]
    qd[a, k] = Rd[a, k, i] + Rd[a, i, k]
    qd[:, 3] = Rd[a, k, j] - Rd[a, j, k]
    q[rows] = qd
    q *= np.where(q[:, 3:] < 0, -1.0, 1.0) / np.linalg.norm(q, axis=1, keepdims=True)
    s = np.linalg.norm(q[:, :3], axis=1)
    angle = 2.0 * np.arctan2(s, q[:, 3])
    scale = np.where(s > 1e-300, angle / np.where(s > 1e-300, s, 1.0), 2.0)
    return (q[:, :3] * scale[:, None]).reshape(*shape, 3)


def invert(T: np.ndarray) -> np.ndarray:
    """Inverse of rigid transforms, (4, 4) or (n, 4, 4)."""
    T = np.asarray(T, dtype=float)
    R = T[..., :3, :3]
    Rt = np.swapaxes(R, -1, -2)
    out = np.zeros_like(T)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", Rt, T[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def rotation_angle(R_a: np.ndarray, R_b: np.ndarray) -> np.ndarray:
    """Angle in radians of the rotation taking ``R_a`` to ``R_b``; (..., 3, 3) -> (...).

    Computed from the skew part and the trace together (atan2), so it is accurate for angles near
    zero as well as near pi: :func:`rotation_angle_rows` on views of the matrices.
    """
    Ra, Rb = np.broadcast_arrays(np.asarray(R_a, float), np.asarray(R_b, float))
    out = rotation_angle_rows(np.moveaxis(Ra, (-2, -1), (0, 1)), np.moveaxis(Rb, (-2, -1), (0, 1)))
    return out if out.ndim else out[()]


def rotation_angle_rows(R_a: np.ndarray, R_b: np.ndarray) -> np.ndarray:
    """:func:`rotation_angle` component-major: (3, 3, ...) rotations indexed [row, column, ...]
    -> (...) radians. The entries of ``R = R_a.T @ R_b`` are summed in the order numpy's einsum
    of the (..., 3, 3) product sums them, so both layouts give the same bytes
    (tests/test_component_major.py)."""
    A, B = R_a, R_b
    R = [[(A[0, i] * B[0, k] + A[1, i] * B[1, k]) + A[2, i] * B[2, k] for k in range(3)]
         for i in range(3)]
    tr = (R[0][0] + R[1][1]) + R[2][2]
    s0, s1, s2 = R[2][1] - R[1][2], R[0][2] - R[2][0], R[1][0] - R[0][1]
    return np.arctan2(0.5 * np.sqrt((s0 * s0 + s1 * s1) + s2 * s2), 0.5 * (tr - 1.0))


def rotation_vector_error(R_target: np.ndarray, R_actual: np.ndarray) -> np.ndarray:
    """Small-rotation error vector (base frame) taking ``R_actual`` to ``R_target``.

    (..., 3, 3) -> (..., 3) radians; the exact rotation vector (axis * angle) of
    ``R = R_target @ R_actual.T``, by :func:`rotation_error_rows` on views of the matrices
    (C-contiguous result).
    """
    Rt, Ra = np.broadcast_arrays(np.asarray(R_target, float), np.asarray(R_actual, float))
    Rt, Ra = np.moveaxis(Rt, (-2, -1), (0, 1)), np.moveaxis(Ra, (-2, -1), (0, 1))
    return np.ascontiguousarray(np.moveaxis(rotation_error_rows(Rt, Ra), 0, -1))


def rotation_error_rows(R_target: np.ndarray, R_actual: np.ndarray) -> np.ndarray:
    """:func:`rotation_vector_error` component-major: (3, 3, ...) rotations, indexed [row,
    column, ...] (each entry an array over the points, e.g. the first three columns of the
    (3, 4, m) rows the forward kinematics streams) -> (3, ...) radians.

    The skew part of ``R = R_target @ R_actual.T`` is ``0.5 * sum_k a_k x t_k`` and its trace
    ``sum_k a_k . t_k`` over the columns ``t_k``, ``a_k`` of the two matrices, which avoids the
    matrix product; every entry is one whole-array operation over the points (the nine-term
    trace is summed in the pairs numpy's reduction of a (3, 3) block uses, so the (..., 3, 3)
    layout of :func:`rotation_vector_error` gives the same bytes; tests/test_transforms.py).
    Within 25 deg of a half turn :func:`rotation_vector` of the product takes over.
    """
    Rt, Ra = R_target, R_actual
    if Rt.shape != Ra.shape:
        Rt, Ra = np.broadcast_arrays(Rt, Ra)
    shape = Rt.shape[2:]
    if not shape:  # one rotation: as a batch of one
        return rotation_error_rows(Rt[..., None], Ra[..., None])[:, 0]
    v = np.empty((3,) + shape)
    tmp = np.empty(shape)
    for c, i, j in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):  # component c of a_k x t_k, summed over k
        acc = v[c]
        for k in range(3):
            x = acc if k == 0 else tmp
            np.multiply(Ra[i, k], Rt[j, k], out=x)
            x -= Ra[j, k] * Rt[i, k]
            if k:
                acc += x
        acc *= 0.5
    p = [Ra[i, k] * Rt[i, k] for i in range(3) for k in range(3)]
    tr = ((p[0] + p[1]) + (p[2] + p[3])) + ((p[4] + p[5]) + (p[6] + p[7])) + p[8]
    c = 0.5 * (tr - 1.0)
    s = np.sqrt((v[0] * v[0] + v[1] * v[1]) + v[2] * v[2])
    ang = np.arctan2(s, c)
    v *= np.where(s > 1e-300, ang / np.where(s > 1e-300, s, 1.0), 1.0)
    far = c < -0.9
    if np.any(far):
        Rtf = np.moveaxis(Rt[:, :, far], (0, 1), (-2, -1))
        Raf = np.moveaxis(Ra[:, :, far], (0, 1), (-2, -1))
        R = np.einsum("...ij,...kj->...ik", np.ascontiguousarray(Rtf), np.ascontiguousarray(Raf))
        v[:, far] = rotation_vector(R).T
    return v


def rot_x(a):
    """Elementary rotation about x, (4, 4); used by tests and link constants."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def rot_y(a):
    """Elementary rotation about y, (4, 4)."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s, 0], [0, 1, 0, 0], [-s, 0, c, 0], [0, 0, 0, 1.0]])


def rot_z(a):
    """Elementary rotation about z, (4, 4)."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def trans(x=0.0, y=0.0, z=0.0):
    """Elementary translation, (4, 4)."""
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def fit_rigid(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares rigid transform ``dst_T_src`` taking points ``src`` onto ``dst``.

    The SVD solution of Arun, Huang & Blostein (1987) with Umeyama's (1991) reflection guard
    (``det R = +1``): it minimises ``sum_i |dst_i - (R src_i + t)|^2``.

    Parameters
    ----------
    src, dst
        (n, 3) float, the same n >= 3 points in the two frames (mm).

    Returns
    -------
    T : (4, 4) ``dst_T_src``
    residual : (n, 3) ``dst - T src`` (mm)
    """
    a = np.asarray(src, float).reshape(-1, 3)
    b = np.asarray(dst, float).reshape(-1, 3)
    if a.shape != b.shape or len(a) < 3:
        raise ValueError("fit_rigid needs the same n >= 3 points in both frames")
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    U, _, Vt = np.linalg.svd((a - ca).T @ (b - cb))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0])
    R = Vt.T @ D @ U.T
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = cb - R @ ca
    return T, b - (a @ R.T + T[:3, 3])


def spread_rank(points: np.ndarray, tol_mm: float = 1e-3) -> int:
    """Number of directions (0..3) along which ``points`` (n, 3) spread more than ``tol_mm``
    (RMS about their centroid): 2 or more is what a rigid fit needs (non-collinear)."""
    p = np.asarray(points, float).reshape(-1, 3)
    if len(p) < 2:
        return 0
    s = np.linalg.svd(p - p.mean(axis=0), compute_uv=False) / np.sqrt(len(p))
    return int(np.sum(s > tol_mm))
