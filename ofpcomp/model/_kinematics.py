"""The kinematic core: every evaluation of the DH + Hayati chain is in this module.

Link transform (paper Eq. 1): ``T_i = Rz(q_i + theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i) Ry(beta_i)``.
The tool pose is ``meas_T_tool = meas_T_base @ T_1 ... T_6 @ dh6_T_flange @ flange_T_tool``.

What is evaluated, and where (everything batch-first: joints ``q`` (n, 6) model joints in
radians, poses (n, 4, 4); frames and points in the measurement (base) frame):

=============================== ============================ ====================================
evaluation                      call                         used by
=============================== ============================ ====================================
tool poses, one or a batch      :meth:`Chain.fk`, :func:`fk` everything
the same as rows (3, 4, n)      ``Chain.fk(q, True)``        the compensation's chord steps
points fixed on the tool        :meth:`Chain.points`         identified/compliant predictors
the compliant chain             :func:`compliant_fk`         compensation, checks, reports
per-link frames 0..k            :meth:`Chain.link_frames`    gravity torques, closed-form IK
joint Jacobian                  :meth:`Chain.joint_jacobian` IK refinement
parameter Jacobian of the tool  :meth:`Chain.param_jacobian` uncertainty propagation
points and their Jacobian       :meth:`Chain.point_jacobian` reference fit, cross-validation
the same, component-major       :meth:`Chain.point_columns`  identification (selected columns)
many parameter sets at once     :meth:`PointModel.positions` DE, SA, LM residuals
one parameter set with Jacobian :meth:`PointModel.columns`   LM, identifiability, start frames
=============================== ============================ ====================================

Two algorithms do all of it. The *forward stream* (:meth:`Chain._chunk`) carries one parameter
set's frame along the chain for many poses; it works on chunks in a (3, 4, m) component-major
layout so that every numpy call streams over a cache-sized block of poses; each link costs two
trigonometric calls, a column rotation and one small matrix product, which is what makes the
pure-numpy batch beat per-pose C++ loops. The per-link frame vectors it records on the way give
every Jacobian; it records only the kinds the wanted columns need, and the columns are written
component-major, (k, 3, m), each a contiguous block - the layout identification's least squares
takes as its (3m, k) Fortran-ordered Jacobian without a copy. The *backward pass* (:meth:`PointModel.positions`) carries a point from the
reflector back to the measurement frame for P parameter sets at once (what a DE population or
an annealing step needs): a vector, not a frame, per link.

Jacobian rows are ``[dp (3, mm); dphi (3, rad)]`` in the measurement (base) frame, where ``dphi``
is the small rotation vector of the tool frame: ``dR = skew(dphi) @ R``.
"""

from __future__ import annotations

import numpy as np

from ofpcomp.model._parameters import N_FULL, Geometry
from ofpcomp.model._robot import RobotModel
from ofpcomp.base import rotation_error_rows, wpr_to_rotation

#: poses per chunk of the streaming core (fits the working set into L2)
CHUNK = 8192
#: entries of the point vector before the point offsets: the 30 DH deviations and ``meas_T_base``
#: (the first 36 entries of :mod:`ofpcomp.model._parameters`)
N_POINT_BASE = 36


class Chain:
    """Link constants of one robot geometry, precomputed once for many evaluations.

    Parameters
    ----------
    robot
        Nominal robot.
    geometry
        Deviations and frames; ``None`` is the nominal robot with identity frames.
    """

    def __init__(self, robot: RobotModel, geometry: Geometry | None = None):
        g = geometry if geometry is not None else Geometry()
        table = robot.dh + g.dh
        self.robot = robot
        self.geometry = g
        self.theta = table[0].copy()
        self.d, self.a, self.alpha, self.beta = table[1], table[2], table[3], table[4]
        # zero frames are exact identities: skip their trigonometry (identification builds a
        # chain per Jacobian)
        self.base = g.base_matrix if g.base.any() else np.eye(4)
        self.tail = robot.flange @ g.tool_matrix if g.tool.any() else robot.flange.copy()
        self._ca, self._sa = np.cos(self.alpha), np.sin(self.alpha)
        C = np.zeros((6, 4, 4))
        C[:, :3] = _link_constants(table)
        C[:, 3, 3] = 1.0
        # (6, 4, 3): transposed 3x4 blocks, the left operand of matmul in the core; ``_CT_dh``
        # ends in DH frame 6, ``_CT`` (the last link times dh6_T_tool) in the tool frame
        self._CT_dh = np.ascontiguousarray(C[:, :3, :].transpose(0, 2, 1))
        C[5] = C[5] @ self.tail
        self.links = C
        self._CT = np.ascontiguousarray(C[:, :3, :].transpose(0, 2, 1))

    # ---- the forward stream ----------------------------------------------------------------
    def _chunk(self, q: np.ndarray, frames: dict | None, CT: np.ndarray | None = None):
        """Propagate one chunk through the first ``k`` links; q (m, k), k <= 6.

        ``frames`` (optional) receives, per link i, views filled in place: ``z``/``o`` axis and
        origin of frame i (the one joint i + 1 turns about), ``x``/``y``/``oq`` (the a-direction,
        the beta axis, the alpha/beta centre) and ``F`` (frame i as (3, 4) rows; ``F[k]`` the end).

        Returns
        -------
        A : (3, 4, m), rows of the end frame (``meas_T_tool[:3]`` with ``CT=None`` and k = 6)
        """
        CT = self._CT if CT is None else CT
        m, k = q.shape
        th = (q + self.theta[:k]).T
        c, s = np.cos(th), np.sin(th)
        A = np.empty((3, 4, m))
        A[:] = self.base[:3, :, None]
        An = np.empty((3, 4, m))
        B = np.empty((3, 3, m))
        tmp = np.empty((3, m))
        for i in range(k):
            ci, si = c[i], s[i]
            # B = A[:, :3] @ Rz(theta): columns x, y rotate; z stays
            np.multiply(A[:, 0], ci, out=B[:, 0])
            np.multiply(A[:, 1], si, out=tmp)
            B[:, 0] += tmp
            np.multiply(A[:, 1], ci, out=B[:, 1])
            np.multiply(A[:, 0], si, out=tmp)
            B[:, 1] -= tmp
            B[:, 2] = A[:, 2]
            if frames is not None:
                if "F" in frames:
                    frames["F"][i] = A
                if "z" in frames:
                    frames["z"][i] = A[:, 2]
                if "o" in frames:
                    frames["o"][i] = A[:, 3]
                if "x" in frames:
                    frames["x"][i] = B[:, 0]
                if "y" in frames:
                    y = frames["y"][i]
                    np.multiply(B[:, 1], self._ca[i], out=y)
                    y += B[:, 2] * self._sa[i]
                if "oq" in frames:
                    oq = frames["oq"][i]
                    np.multiply(B[:, 2], self.d[i], out=oq)
                    oq += A[:, 3]
                    oq += B[:, 0] * self.a[i]
            # A_new = [B | o] @ C_i   (C_i constant)
            np.matmul(CT[i], B, out=An)
            An[:, 3] += A[:, 3]
            A, An = An, A
        if frames is not None and "F" in frames:
            frames["F"][k] = A
        return A

    def _stream(self, q: np.ndarray, kinds: tuple, n_frames: int, CT=None,
                component_major: bool = False):
        """Run :meth:`_chunk` over all chunks: end frames (n, 4, 4) - or their rows (3, 4, n)
        with ``component_major`` - and the recorded ``kinds`` as (n_frames, 3, n) or, for ``F``,
        (n_frames, 3, 4, n) arrays."""
        n, k = q.shape
        fr = {kind: np.empty((n_frames, 3, 4, n) if kind == "F" else (n_frames, 3, n))
              for kind in kinds}
        if component_major:
            T = np.empty((3, 4, n))
        else:
            T = np.empty((n, 4, 4))
            T[:, 3, :] = (0.0, 0.0, 0.0, 1.0)
        for s in range(0, n, CHUNK):
            sl = slice(s, s + CHUNK)
            view = {kind: v[..., sl] for kind, v in fr.items()} if kinds else None
            A = self._chunk(q[sl], view, CT)
            if component_major:
                T[..., sl] = A
            else:
                T[sl, :3, :] = A.transpose(2, 0, 1)
        return T, fr

    def fk(self, q: np.ndarray, component_major: bool = False) -> np.ndarray:
        """Tool poses ``meas_T_tool``: (n, 6) model joints (rad) -> (n, 4, 4), or with
        ``component_major`` their rows ``[R | p]`` (3, 4, n)."""
        return self._stream(_check_joints(q), (), 0, component_major=component_major)[0]

    def points(self, q: np.ndarray, offsets: np.ndarray) -> np.ndarray:
        """(n, 3) positions of points fixed in the tool frame: ``meas_T_tool @ offsets``.

        q : (n, 6) model joints (rad); offsets : (n, 3) mm in the tool frame, one per pose.
        """
        T = self.fk(q)
        return T[:, :3, 3] + np.einsum("nij,nj->ni", T[:, :3, :3], offsets)

    def frames(self, q: np.ndarray, kinds=("z", "o", "x", "y", "oq")):
        """Tool poses plus the per-link frame vectors the Jacobians need.

        Returns
        -------
        T : (n, 4, 4) tool poses
        fr : dict of (6, 3, n) arrays: ``z``/``o`` axis and origin of the frame joint i turns
            about, ``x`` the a-direction, ``y`` the beta axis and ``oq`` the alpha/beta centre.
        """
        return self._stream(_check_joints(q), tuple(kinds), 6)

    def link_frames(self, q: np.ndarray):
        """DH frames 0..k (frame 0 is ``meas_T_base``, frame k ends link k, without flange and
        tool) for the first k joints.

        Parameters
        ----------
        q : (n, k) model joints (rad), 1 <= k <= 6

        Returns
        -------
        R : (k + 1, n, 3, 3) rotations, p : (k + 1, n, 3) origins (mm)
        """
        q = np.atleast_2d(np.asarray(q, float))
        if q.ndim != 2 or not 1 <= q.shape[1] <= 6:
            raise ValueError(f"joints must have shape (n, k), k <= 6, got {q.shape}")
        F = self._stream(q, ("F",), q.shape[1] + 1, self._CT_dh)[1]["F"]
        return F[:, :, :3].transpose(0, 3, 1, 2), F[:, :, 3].transpose(0, 2, 1)

    def frame_rows(self, q: np.ndarray) -> np.ndarray:
        """(7, 3, 4, n): the rows ``[R | p]`` of DH frames 0..6 (as :meth:`link_frames`,
        component-major: each entry a contiguous (n,) array) for (n, 6) model joints (rad)."""
        return self._stream(_check_joints(q), ("F",), 7, self._CT_dh)[1]["F"]

    # ---- Jacobians ---------------------------------------------------------------------------
    def joint_jacobian(self, q: np.ndarray, component_major: bool = False):
        """Geometric Jacobian of the tool pose w.r.t. the model joints.

        Returns
        -------
        T : (n, 4, 4) tool poses - or their rows (3, 4, n) with ``component_major``
        J : (n, 6, 6) rows [dp; dphi], columns q1..q6
        """
        T, fr = self._stream(_check_joints(q), ("z", "o"), 6, component_major=component_major)
        p = T[:, 3] if component_major else T[:, :3, 3].T  # (3, n)
        z, o = fr["z"], fr["o"]
        Jc = np.empty((6, 6, p.shape[1]))  # [joint (column), row, pose]
        _cross(z, p[None] - o, out=Jc[:, :3])
        Jc[:, 3:] = z
        return T, np.ascontiguousarray(Jc.transpose(2, 1, 0))

    def _base_columns(self, fr: dict, p: np.ndarray, mask: np.ndarray, C: np.ndarray):
        """Fill ``C[:mask.sum()]`` (k, 3, n) with d p / d (the selected DH deviations and base
        xyzwpr, ``mask`` (36,) bool) of points p (3, n) that move with the tool, from the frame
        vectors of :meth:`frames` (only the kinds the selection needs)."""
        r = 0
        for g, kind in enumerate(("z", "z", "x", "x", "y")):
            js = np.flatnonzero(mask[6 * g:6 * g + 6])
            out = C[r:r + len(js)]
            r += len(js)
            if not len(js):
                continue
            if g == 0:  # turning joint i moves the point about axis z through o
                _cross(fr[kind][js], p[None] - fr["o"][js], out=out)
            elif g >= 3:  # alpha / beta turn about x / y through the alpha/beta centre
                _cross(fr[kind][js], p[None] - fr["oq"][js], out=out)
            else:  # d along z, a along x
                out[:] = fr[kind][js]
        for c in np.flatnonzero(mask[30:33]):  # base translation
            C[r] = 0.0
            C[r, c] = 1.0
            r += 1
        cs = np.flatnonzero(mask[33:36])
        if len(cs):  # base rotations R = Rz(r) Ry(p) Rx(w) about its origin
            bax = _wpr_axes(*self.geometry.base[3:]).T[cs]
            _cross(bax[:, :, None], (p - self.base[:3, 3, None])[None], out=C[r:r + len(cs)])

    def param_jacobian(self, q: np.ndarray, mask: np.ndarray | None = None):
        """Jacobian of the tool pose w.r.t. the 42 full parameters (see :mod:`ofpcomp.model._parameters`).

        Parameters
        ----------
        q
            (n, 6) model joints, rad.
        mask
            (42,) bool: columns to return (all when ``None``).

        Returns
        -------
        T : (n, 4, 4) tool poses
        J : (n, 6, k) rows [dp; dphi], k = mask.sum()
        """
        T, fr = self.frames(q)
        n = len(T)
        sel = np.ones(N_FULL, bool) if mask is None else np.asarray(mask, bool)
        row = np.cumsum(sel) - 1  # each selected parameter's column in the result
        cols = np.zeros((int(sel.sum()), 6, n))  # only the columns asked for are computed
        self._base_columns(fr, T[:, :3, 3].T, sel[:N_POINT_BASE], cols[:, :3])
        for first, kind in ((0, "z"), (18, "x"), (24, "y")):  # turns about z, x, y of frame i
            js = np.flatnonzero(sel[first:first + 6])
            cols[row[first + js], 3:] = fr[kind][js]
        cs = np.flatnonzero(sel[33:36])
        cols[row[33 + cs], 3:] = _wpr_axes(*self.geometry.base[3:]).T[cs][:, :, None]
        # tool: translation along flange axes; rotations about flange-expressed wpr axes
        if sel[36:42].any():
            R_tool = self.geometry.tool_matrix[:3, :3]
            R_fl = T[:, :3, :3] @ R_tool.T  # (n, 3, 3) flange rotation in meas frame
            tax = _wpr_axes(*self.geometry.tool[3:])
            for k in range(3):
                if sel[36 + k]:
                    cols[row[36 + k], :3] = R_fl[:, :, k].T
                if sel[39 + k]:
                    cols[row[39 + k], 3:] = (R_fl @ tax[:, k]).T
        return T, cols.transpose(2, 1, 0)

    def point_jacobian(self, q: np.ndarray, offsets: np.ndarray, target: np.ndarray | None = None):
        """Positions of points fixed in the tool frame and their Jacobian.

        Parameters
        ----------
        q : (n, 6) model joints, rad
        offsets : (K, 3) point offsets in the tool frame (mm), e.g. reflectors on the flange
        target : (n,) int offset of each pose (all 0 when ``None``)

        Returns
        -------
        p : (n, 3) positions (mm)
        J : (n, 3, 36 + 3K) d p / d (DH deviations, ``meas_T_base`` xyzwpr, offsets x, y, z of
            offset 0, 1, ...): the point vector of :class:`PointModel` without compliance
        """
        p, C = self.point_columns(q, offsets, target)
        return p.T.copy(), np.ascontiguousarray(C.transpose(2, 1, 0))

    def point_columns(self, q: np.ndarray, offsets: np.ndarray, target: np.ndarray | None = None,
                      mask: np.ndarray | None = None):
        """:meth:`point_jacobian` component-major and only the columns asked for: the layout
        identification solves in (a column is one contiguous block, no transposition).

        Parameters
        ----------
        q : (n, 6) model joints, rad
        offsets : (K, 3) point offsets in the tool frame (mm)
        target : (n,) int offset of each pose (all 0 when ``None``)
        mask : (36 + 3K,) bool, the columns wanted (all when ``None``)

        Returns
        -------
        p : (3, n) positions (mm)
        C : (k, 3, n) d p / d (the selected entries of the point vector), k = mask.sum()
        """
        q = _check_joints(q)
        offsets = np.asarray(offsets, float).reshape(-1, 3)
        K, n = len(offsets), len(q)
        size = N_POINT_BASE + 3 * K
        mask = np.ones(size, bool) if mask is None else np.asarray(mask, bool)
        if mask.shape != (size,):
            raise ValueError(f"mask must have shape ({size},), got {mask.shape}")
        tix = np.zeros(n, int) if target is None else np.asarray(target, int)
        groups = mask[:30].reshape(5, 6).any(axis=1)  # dtheta, dd, da, dalpha, dbeta
        kinds = tuple(k for k, need in (("z", groups[0] or groups[1]), ("o", groups[0]),
                                        ("x", groups[2] or groups[3]), ("y", groups[4]),
                                        ("oq", groups[3] or groups[4])) if need)
        E, fr = self._stream(q, kinds, 6, component_major=True)  # E (3, 4, n) tool rows
        v = offsets.T[:, tix] if K > 1 else offsets[0][:, None]
        p = E[:, 3] + E[:, 0] * v[0]
        p += E[:, 1] * v[1]
        p += E[:, 2] * v[2]
        C = np.empty((int(mask.sum()), 3, n))
        self._base_columns(fr, p, mask[:N_POINT_BASE], C)
        r = int(mask[:N_POINT_BASE].sum())
        for c in N_POINT_BASE + np.flatnonzero(mask[N_POINT_BASE:]):
            # d p / d offset = the tool rotation, in the offset's own columns
            k, axis = divmod(int(c) - N_POINT_BASE, 3)
            if K == 1:
                C[r] = E[:, axis]
            else:
                np.multiply(E[:, axis], tix == k, out=C[r])
            r += 1
        return p, C


class PointModel:
    """Points fixed on the flange at fixed joints, for one or many parameter sets: the model of
    identification.

    Point vector (length ``36 + 3K``, plus 4 with loading torques), mm and rad:

    =========== ==========================================================================
    index       meaning
    =========== ==========================================================================
    0-29        DH deviations, the first 30 entries of :mod:`ofpcomp.model._parameters`
    30-35       ``meas_T_base`` as x, y, z, w, p, r
    36 + 3k ..  position (x, y, z) of point (reflector) k on the flange
    36 + 3K ..  with ``tau`` only: compliances of joints 2..5 in units of ``tau``'s scale; the
                joints become the loaded ones, ``q_j + c_j tau_j(q)``
    =========== ==========================================================================

    Parameters
    ----------
    robot : nominal robot
    q : (m, 6) commanded model joints, rad
    target : (m,) int, the point (0 .. K-1) each pose sees
    n_targets : K
    tau : (m, 4) joint 2..5 deflection per unit compliance (rad), or ``None`` (rigid)
    """

    def __init__(self, robot: RobotModel, q: np.ndarray, target: np.ndarray, n_targets: int,
                 tau: np.ndarray | None = None):
        self.robot = robot
        self.q = np.asarray(q, float)
        self.target = np.asarray(target, int)
        self.K = int(n_targets)
        self.tau = None if tau is None else np.asarray(tau, float).T.copy()  # (4, m)
        self.n = N_POINT_BASE + 3 * self.K + (0 if tau is None else 4)
        self.compliance = slice(N_POINT_BASE + 3 * self.K, self.n)
        th = self.q + robot.dh[0]  # (m, 6) q + nominal offset
        self._th = th.T.copy()  # (6, m)
        self._cq = np.cos(self._th)
        self._sq = np.sin(self._th)
        self._flange_identity = bool(np.array_equal(robot.flange, np.eye(4)))

    def __len__(self) -> int:
        return len(self.q)

    # ---- many parameter sets: the backward pass ------------------------------------------------
    def _trig(self, X: np.ndarray):
        """cos, sin of the joint angles ``q + offset`` (+ deflection): (6, m) rigid, else
        (P, 6, m) for the P parameter sets of X."""
        if self.tau is None:
            return self._cq, self._sq
        th = np.repeat(self._th[None], len(X), axis=0)
        th[:, 1:5] += X[:, self.compliance, None] * self.tau[None]
        return np.cos(th), np.sin(th)

    def _links(self, X: np.ndarray) -> np.ndarray:
        """(P, 6, 3, 4): ``Rz(dtheta) Tz(d) Tx(a) Rx(alpha) Ry(beta)`` per link; the last link
        includes ``dh6_T_flange``."""
        P = len(X)
        tab = self.robot.dh[None] + X[:, :30].reshape(P, 5, 6)
        dth = tab[:, 0] - self.robot.dh[0]  # the nominal offset sits in the precomputed joint trig
        C = _link_constants(tab)
        F = self.robot.flange
        if not self._flange_identity:
            last = C[:, 5].copy()
            C[:, 5, :, :3] = last[..., :3] @ F[:3, :3]
            C[:, 5, :, 3] = last[..., :3] @ F[:3, 3] + last[..., 3]
        c, s = np.cos(dth)[..., None], np.sin(dth)[..., None]
        D = np.empty_like(C)
        D[..., 0, :] = c * C[..., 0, :] - s * C[..., 1, :]
        D[..., 1, :] = s * C[..., 0, :] + c * C[..., 1, :]
        D[..., 2, :] = C[..., 2, :]
        return D

    def positions(self, X: np.ndarray) -> np.ndarray:
        """Model positions for many parameter sets.

        Parameters
        ----------
        X : (P, n) point vectors (or one (n,))

        Returns
        -------
        (P, 3, m) float, mm, in the measurement frame
        """
        X = np.atleast_2d(np.asarray(X, float))
        D = self._links(X)
        if len(X) == 1:  # one set (LM residuals): plain 2-D products, no population axis
            return self._positions_one(X[0], D[0])[None]
        T = X[:, N_POINT_BASE:N_POINT_BASE + 3 * self.K].reshape(len(X), -1, 3)
        v = T[:, self.target].transpose(0, 2, 1)  # (P, 3, m) offsets on the flange
        cq, sq = self._trig(X)
        for i in range(5, -1, -1):  # from the flange back to the base, one vector per link
            Di = D[:, i]
            n = np.matmul(Di[:, :, :3], v)
            n += Di[:, :, 3:4]
            c, s = cq[..., i, :], sq[..., i, :]
            x0, x1 = n[:, 0], n[:, 1]
            r0 = x0 * c
            r0 -= x1 * s
            x1 *= c
            x1 += x0 * s
            n[:, 0] = r0
            v = n
        out = np.matmul(wpr_to_rotation(X[:, 33:36]), v)
        out += X[:, 30:33, None]
        return out

    def _positions_one(self, x: np.ndarray, D: np.ndarray) -> np.ndarray:
        """(3, m) positions of one parameter set; D (6, 3, 4) its link constants."""
        T = x[N_POINT_BASE:N_POINT_BASE + 3 * self.K].reshape(self.K, 3)
        v = T.T[:, self.target] if self.K > 1 else np.repeat(T.T, len(self.q), axis=1)
        cq, sq = self._trig(x[None])
        if cq.ndim == 3:
            cq, sq = cq[0], sq[0]
        for i in range(5, -1, -1):
            n = D[i, :, :3] @ v
            n += D[i, :, 3:4]
            v = n
            r0 = n[0] * cq[i] - n[1] * sq[i]
            n[1] = n[0] * sq[i] + n[1] * cq[i]
            n[0] = r0
        out = wpr_to_rotation(x[33:36]) @ v
        out += x[30:33, None]
        return out

    # ---- one parameter set: the forward stream, with the Jacobian -------------------------------
    def joints(self, x: np.ndarray) -> np.ndarray:
        """(m, 6) the joints the model evaluates for point vector ``x``: loaded with compliance."""
        if self.tau is None:
            return self.q
        q = self.q.copy()
        q[:, 1:5] += (x[self.compliance, None] * self.tau).T
        return q

    def chain(self, x: np.ndarray) -> Chain:
        """The :class:`Chain` of point vector ``x`` (tool = flange)."""
        return Chain(self.robot, Geometry(x[:30].reshape(5, 6), x[30:36]))

    def jacobian(self, x: np.ndarray):
        """Positions and Jacobian of one parameter set.

        Returns
        -------
        p : (m, 3) positions (mm)
        J : (m, 3, n) d p / d x; a compliance column is the joint column times ``tau``
        """
        p, C = self.columns(x)
        return p.T.copy(), np.ascontiguousarray(C.transpose(2, 1, 0))

    def columns(self, x: np.ndarray, mask: np.ndarray | None = None):
        """Positions and the selected Jacobian columns of one parameter set, component-major
        (:meth:`Chain.point_columns`): what identification's least squares solves with.

        Parameters
        ----------
        x : (n,) point vector
        mask : (n,) bool, the columns wanted (all when ``None``)

        Returns
        -------
        p : (3, m) positions (mm)
        C : (k, 3, m) d p / d x[mask]; a compliance column is the joint column times ``tau``
        """
        x = np.asarray(x, float)
        mask = np.ones(self.n, bool) if mask is None else np.asarray(mask, bool)
        if mask.shape != (self.n,):
            raise ValueError(f"mask must have shape ({self.n},), got {mask.shape}")
        offsets = x[N_POINT_BASE:N_POINT_BASE + 3 * self.K].reshape(self.K, 3)
        geo = mask[:N_POINT_BASE + 3 * self.K]
        comp = mask[self.compliance]
        if not comp.any():
            return self.chain(x).point_columns(self.joints(x), offsets, self.target, geo)
        need = geo.copy()
        need[1:5] = True  # a compliance column is the column of its joint angle
        p, G = self.chain(x).point_columns(self.joints(x), offsets, self.target, need)
        at = np.cumsum(need) - 1
        C = np.empty((int(mask.sum()), 3, len(self.q)))
        ng = int(geo.sum())
        C[:ng] = G[at[geo]] if ng < len(G) else G
        for r, j in enumerate(np.flatnonzero(comp)):
            np.multiply(G[at[1 + j]], self.tau[j], out=C[ng + r])
        return p, C


def _link_constants(table: np.ndarray) -> np.ndarray:
    """``Tz(d) Tx(a) Rx(alpha) Ry(beta)`` of each link as (3, 4) rows: (..., 5, 6) DH tables
    (theta, d, a, alpha, beta per joint) -> (..., 6, 3, 4)."""
    d, a, al, be = table[..., 1, :], table[..., 2, :], table[..., 3, :], table[..., 4, :]
    ca, sa, cb, sb = np.cos(al), np.sin(al), np.cos(be), np.sin(be)
    C = np.zeros(d.shape + (3, 4))
    C[..., 0, 0], C[..., 0, 2] = cb, sb
    C[..., 1, 0], C[..., 1, 1], C[..., 1, 2] = sa * sb, ca, -sa * cb
    C[..., 2, 0], C[..., 2, 1], C[..., 2, 2] = -ca * sb, sa, ca * cb
    C[..., 0, 3], C[..., 2, 3] = a, d
    return C


def _cross(a: np.ndarray, b: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Cross product along axis 1 of (k, 3, n) arrays (broadcasting; cheaper than np.cross),
    written into ``out`` when given (no temporaries beyond one (k, n) product)."""
    if out is None:
        out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    a0, a1, a2 = a[:, 0], a[:, 1], a[:, 2]
    b0, b1, b2 = b[:, 0], b[:, 1], b[:, 2]
    for c, (u, v, w, z) in enumerate(((a1, b2, a2, b1), (a2, b0, a0, b2), (a0, b1, a1, b0))):
        np.multiply(u, v, out=out[:, c])
        out[:, c] -= w * z
    return out


def _wpr_axes(w: float, p: float, r: float) -> np.ndarray:
    """(3, 3) columns: the rotation axes of w, p, r in ``R = Rz(r) Ry(p) Rx(w)``."""
    cr, sr, cp, sp = np.cos(r), np.sin(r), np.cos(p), np.sin(p)
    return np.array([[cr * cp, -sr, 0.0], [sr * cp, cr, 0.0], [-sp, 0.0, 1.0]])


def _check_joints(q) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    if q.ndim == 1:
        q = q[None]
    if q.ndim != 2 or q.shape[1] != 6:
        raise ValueError(f"joints must have shape (n, 6), got {q.shape}")
    return q


def fk(robot: RobotModel, q: np.ndarray, geometry: Geometry | None = None) -> np.ndarray:
    """Tool poses ``meas_T_tool`` for model joints.

    Parameters
    ----------
    robot
        Nominal robot.
    q
        (n, 6) or (6,) model joints, rad.
    geometry
        Deviations, base and tool frames (nominal robot, identity frames when ``None``).

    Returns
    -------
    (n, 4, 4) float (a (6,) input gives (1, 4, 4)).
    """
    return Chain(robot, geometry).fk(q)


def fk_controller(robot: RobotModel, J: np.ndarray, geometry: Geometry | None = None) -> np.ndarray:
    """Tool poses for controller joints (rad), (n, 6) -> (n, 4, 4)."""
    return fk(robot, robot.from_controller(_check_joints(J)), geometry)


def link_frames(robot: RobotModel, q: np.ndarray):
    """Nominal DH frames 0..6 in the robot base frame (:meth:`Chain.link_frames`).

    Returns
    -------
    R : (7, n, 3, 3) rotations, p : (7, n, 3) origins (mm); index 0 is the base
    """
    return Chain(robot).link_frames(q)


def compliant_fk(robot: RobotModel, geometry, compliance, q: np.ndarray) -> np.ndarray:
    """(n, 4, 4) poses of the compliant model: ``FK_geometry(q + dq(q))`` (rigid without one).

    ``compliance``: a :class:`ofpcomp.model._compliance.JointCompliance` (its ``loaded(robot, q)``
    gives the joints under gravity) or ``None``.
    """
    q = np.atleast_2d(np.asarray(q, float))
    return Chain(robot, geometry).fk(q if compliance is None else compliance.loaded(robot, q))


def pose_error(T_target: np.ndarray, T_actual: np.ndarray) -> np.ndarray:
    """(n, 6) error ``[p_target - p; phi]`` with ``R_target = exp(skew(phi)) R_actual``:
    :func:`pose_error_rows` on views of the poses (the same bytes), C-contiguous."""
    Tt, Ta = np.broadcast_arrays(np.asarray(T_target, float), np.asarray(T_actual, float))
    rows = [np.moveaxis(T[..., :3, :], (-2, -1), (0, 1)) for T in (Tt, Ta)]
    return np.ascontiguousarray(np.moveaxis(pose_error_rows(*rows), 0, -1))


def pose_error_rows(target_rows: np.ndarray, actual_rows: np.ndarray) -> np.ndarray:
    """:func:`pose_error` component-major: the rows ``[R | p]`` of target and reached poses,
    (3, 4, ...) each (what :meth:`Chain._stream` gives with ``component_major``) -> (6, ...)
    ``[p_target - p; phi]``, every entry one whole-array operation over the points."""
    e = np.empty((6,) + actual_rows.shape[2:])
    np.subtract(target_rows[:, 3], actual_rows[:, 3], out=e[:3])
    e[3:] = rotation_error_rows(target_rows[:, :3], actual_rows[:, :3])
    return e
