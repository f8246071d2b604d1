"""The calibration's uncertainty carried to the path: how well is each compensated point known?

A compensated program puts the identified robot exactly on the target; the real robot differs
from the identified one by the estimation error ``dx`` of the DH deviations, so it reaches
``target + J_p(q) dx`` with ``J_p`` the position rows of the parameter Jacobian at the program's
joints (the cell's TCP, :meth:`ofpcomp.model._kinematics.Chain.param_jacobian`). With the calibration's
covariance ``C`` of the identified deviations (its ``covariance`` field, Cramer-Rao at the
estimated noise) the TCP position at each point has the 3 x 3 covariance
``S = J_p C J_p^T`` (linear propagation; the deviations are micrometres and microradians, where
the model is linear to far better than the 10 % a Monte-Carlo check allows).

Reported per point: ``sigma_mm = sqrt(trace S)`` (the RMS length of the position error, the
figure to set beside the deviation norm), its parts along the tool axis (depth of cut) and across
it, and the principal axis of ``S``. Parameters the calibration fixed (dependent, or not resolved
at its noise) carry no variance here; whether the TCP depends on them is the check of
:mod:`ofpcomp.calibration._observability`.

:func:`chain_uncertainty` is the whole chain of a measured cell (docs/cell.md): the parameter
covariance including the measurement frame and the reflectors, carried through how the
workpiece and the tool are tied to them, plus the workpiece datum fit.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ofpcomp.model import Chain
from ofpcomp.model import N_FULL, NAMES, Geometry
from ofpcomp.model import RobotModel
from ofpcomp.base import chunks, xyzwpr_to_matrix


#: the uncertainty's chunks are this share of :data:`ofpcomp.base.CHUNK_POINTS` (8192 points):
#: its parameter Jacobian and the frames it is made of take about 6 kB per point
UNCERTAINTY_SHARE = 6


#: the upper triangle of a 3 x 3 covariance, row by row: what :attr:`TcpUncertainty.
#: covariance_upper` keeps per point (the matrices are symmetric to the bit)
_UPPER = (np.array([0, 0, 0, 1, 1, 2]), np.array([0, 1, 2, 1, 2, 2]))


@dataclass
class TcpUncertainty:
    """Standard deviation of the TCP position along a path, from the calibration.

    Attributes
    ----------
    sigma_mm : (n,) sqrt(trace S): RMS length of the TCP position error (mm)
    normal_mm : (n,) along the tool axis (mm)
    tangential_mm : (n,) across the tool axis, RMS of the in-plane error (mm)
    covariance_upper : (n, 6) S's upper triangle (S00, S01, S02, S11, S12, S22), mm^2: what is
        kept of S (a long path's (n, 3, 3) matrices and eigenvectors are made when asked for,
        :attr:`covariance`, :attr:`principal_mm`, :attr:`principal_axis`)
    """

    sigma_mm: np.ndarray
    normal_mm: np.ndarray
    tangential_mm: np.ndarray
    covariance_upper: np.ndarray
    #: what the figure does not include (unidentifiable directions accepted, frames given
    #: instead of measured, a calibration file without frame covariance); empty when complete
    leaves_out: list = field(default_factory=list)
    #: mean sigma (mm) of each source alone: ``parameters`` (robot, measurement frame and
    #: reflectors, correlated), ``workpiece`` (the datum fit)
    components: dict = field(default_factory=dict)

    @property
    def covariance(self) -> np.ndarray:
        """(n, 3, 3) S, mm^2."""
        return _full(self.covariance_upper)

    def _principal(self):
        n = len(self.covariance_upper)
        w, V = np.empty(n), np.empty((n, 3))
        for sl in chunks(n, share=UNCERTAINTY_SHARE):
            wc, Vc = np.linalg.eigh(_full(self.covariance_upper[sl]))
            w[sl], V[sl] = wc[:, -1], Vc[:, :, -1]
        return np.sqrt(np.maximum(w, 0.0)), V

    @property
    def principal_mm(self) -> np.ndarray:
        """(n,) largest standard deviation in any direction (mm)."""
        return self._principal()[0]

    @property
    def principal_axis(self) -> np.ndarray:
        """(n, 3) its unit direction, in the frame of the joints' Jacobian (base)."""
        return self._principal()[1]

    def stats(self) -> dict:
        """``{"mean_mm", "median_mm", "p95_mm", "max_mm", "normal_max_mm",
        "tangential_max_mm"}`` of the per-point standard deviations."""
        s = self.sigma_mm
        if len(s) == 0:
            return {k: 0.0 for k in ("mean_mm", "median_mm", "p95_mm", "max_mm",
                                     "normal_max_mm", "tangential_max_mm")}
        return {"mean_mm": float(s.mean()), "median_mm": float(np.median(s)),
                "p95_mm": float(np.percentile(s, 95)), "max_mm": float(s.max()),
                "normal_max_mm": float(self.normal_mm.max()),
                "tangential_max_mm": float(self.tangential_mm.max())}


def dh_covariance(calibration) -> tuple[np.ndarray, np.ndarray] | None:
    """(mask, C) of the DH deviations in a calibration's ``covariance`` field, or None when it
    has none.

    Returns
    -------
    mask : (42,) bool, the identified DH deviations (:mod:`ofpcomp.model._parameters` order)
    C : (k, k) float, their covariance in that order (mm, rad)
    """
    found = parameter_covariance(calibration)
    if found is None:
        return None
    names, C = found
    dh = [i for i, n in enumerate(names) if n in NAMES[:30]]
    if not dh:
        return None
    idx = np.array([NAMES.index(names[i]) for i in dh])
    order = np.argsort(idx)
    sel = np.array(dh)[order]
    mask = np.zeros(N_FULL, bool)
    mask[idx] = True
    return mask, C[np.ix_(sel, sel)]


def parameter_covariance(calibration) -> tuple[list, np.ndarray] | None:
    """(names, C) of every parameter in a calibration's ``covariance`` field (DH deviations,
    measurement frame ``base_*``, reflector positions ``target*``), in the file's order; None
    when it has none."""
    cov = getattr(calibration, "covariance", None)
    if not cov:
        return None
    return list(cov["names"]), np.asarray(cov["matrix"], float)


def tcp_uncertainty(robot: RobotModel, geometry: Geometry, q: np.ndarray, mask: np.ndarray,
                    C: np.ndarray, axes: np.ndarray | None = None) -> TcpUncertainty:
    """Linear propagation of a parameter covariance to the TCP position.

    Parameters
    ----------
    robot : nominal robot
    geometry : identified deviations with the cell's TCP as tool (the compensation's geometry)
    q : (n, 6) model joints (rad), e.g. the compensated ones
    mask : (42,) bool, the parameters ``C`` is over, in :mod:`ofpcomp.model._parameters` order
    C : (k, k) covariance (mm, rad)
    axes : (n, 3) unit tool axes in the base frame (default: -z of the TCP)

    Returns
    -------
    TcpUncertainty
    """
    chain, C = Chain(robot, geometry), np.asarray(C, float)
    q, axes = np.asarray(q, float), None if axes is None else np.asarray(axes, float)
    out = _empty(len(q))
    for sl in chunks(len(q), share=UNCERTAINTY_SHARE):  # the (k, 6, m) Jacobian per chunk
        T, J = chain.param_jacobian(q[sl], mask)
        rows = _rows(J)  # (k, 6, m), the parameter columns component-major
        S = _propagate(rows[:, :3], C)
        _fill_rows(out, sl, S, (-T[:, :3, 2] if axes is None else axes[sl]).T)
    return out


def _empty(n: int, **kw) -> TcpUncertainty:
    """A TcpUncertainty of ``n`` points to be filled chunk by chunk (:func:`_fill_rows`)."""
    return TcpUncertainty(np.empty(n), np.empty(n), np.empty(n), np.empty((n, 6)), **kw)


def _full(upper: np.ndarray) -> np.ndarray:
    """(n, 3, 3) symmetric matrices of their (n, 6) upper triangles (:data:`_UPPER`)."""
    S = np.empty((len(upper), 3, 3))
    S[:, _UPPER[0], _UPPER[1]] = upper
    S[:, _UPPER[1], _UPPER[0]] = upper
    return S


def _rows(J: np.ndarray) -> np.ndarray:
    """(k, 6, m) component-major columns of a parameter Jacobian (m, 6, k) (no copy when it is
    the transposed view :meth:`ofpcomp.model.Chain.param_jacobian` returns)."""
    return np.ascontiguousarray(np.asarray(J).transpose(2, 1, 0))


def _propagate(J: np.ndarray, C: np.ndarray) -> np.ndarray:
    """(3, 3, m) ``S = J C J^T`` per point of component-major position rows ``J`` (k, 3, m)
    and a (k, k) covariance.

    ``G = C J`` is one matrix product over the chunk ((k, k) by (k, 3 m): each point's entries
    are the dot products of C's rows with its own columns), then ``S_ab = sum_i J_ai G_ib``
    row by row over the parameters (the entries a <= b; S is symmetric by construction). The
    same matrix as a per-point ``J C J^T`` to rounding (tests/test_uncertainty.py holds it to
    1e-12 relative against the dense (n, 3, k) products)."""
    k, _, m = J.shape
    S = np.empty((3, 3, m))
    if k == 0:
        S[:] = 0.0
        return S
    J = np.ascontiguousarray(J)
    G = (np.asarray(C, float) @ J.reshape(k, 3 * m)).reshape(k, 3, m)
    for a, b in zip(*_UPPER):
        S[a, b] = np.einsum("im,im->m", J[:, a], G[:, b])
        if a != b:
            S[b, a] = S[a, b]
    return S


def _rotate(R: np.ndarray, S: np.ndarray) -> np.ndarray:
    """(3, 3, m) ``R S R^T`` of component-major symmetric matrices ``S`` (3, 3, m), R (3, 3)."""
    RS = np.einsum("ac,cdm->adm", R, S)
    out = np.empty_like(S)
    for a, b in zip(*_UPPER):
        out[a, b] = RS[a, 0] * R[b, 0] + RS[a, 1] * R[b, 1] + RS[a, 2] * R[b, 2]
        if a != b:
            out[b, a] = out[a, b]
    return out


def _fill_rows(out: TcpUncertainty, sl: slice, S: np.ndarray, ax: np.ndarray) -> None:
    """Fill ``out[sl]`` from component-major (3, 3, m) covariances and (3, m) unit tool axes
    (the same frame): the trace, its part along the axis and the upper triangle."""
    tr = S[0, 0] + S[1, 1] + S[2, 2]
    along = (ax[0] * ax[0]) * S[0, 0] + (ax[1] * ax[1]) * S[1, 1] + (ax[2] * ax[2]) * S[2, 2] \
        + 2.0 * ((ax[0] * ax[1]) * S[0, 1] + (ax[0] * ax[2]) * S[0, 2] + (ax[1] * ax[2]) * S[1, 2])
    out.sigma_mm[sl] = np.sqrt(np.maximum(tr, 0.0))
    out.normal_mm[sl] = np.sqrt(np.maximum(along, 0.0))
    out.tangential_mm[sl] = np.sqrt(np.maximum(tr - along, 0.0))
    out.covariance_upper[sl] = S[_UPPER[0], _UPPER[1]].T


def chain_jacobian(robot: RobotModel, calibration, geometry: Geometry, q: np.ndarray,
                   names, frame_measured: bool, tool_sensitivity: dict | None):
    """Jacobian of the compensated TCP pose, in the measurement frame, w.r.t. calibration
    parameters ``names`` (DH, ``base_*``, ``target*``), with the cell's frames as they are tied:

    * the workpiece measured in the tracker frame (``frame_measured``): the TCP's place on the
      part moves with ``meas_T_base`` (the base columns); given in the base frame it does not;
    * the tool fitted onto the reflectors (``tool_sensitivity``: parameter -> (6,) flange-frame
      derivative of the TCP position and rotation): the reflector columns move the TCP through
      the fit.

    Returns
    -------
    T : (n, 4, 4) ``meas_T_tcp`` of the identified chain
    J : (n, 6, len(names)) rows [dp (mm); dphi (rad)] per parameter unit (mm, rad)
    """
    T, (J,) = chain_jacobians(robot, calibration, geometry, q, [names], frame_measured,
                              tool_sensitivity)
    return T, J


def chain_columns(robot: RobotModel, calibration, geometry: Geometry, q: np.ndarray, names,
                  frame_measured: bool, tool_sensitivity: dict | None):
    """One pass of the chain's parameter Jacobian for the calibration parameters ``names``
    (as :func:`chain_jacobian`, without making its (n, 6, len(names)) array), component-major.

    Returns
    -------
    T : (n, 4, 4) ``meas_T_tcp``
    row : ``row(name)`` -> (6, n) the Jacobian's column of that parameter as rows [dp; dphi]
        (contiguous, a view of the pass's columns), or None where the TCP does not move with it
        (a zero column of :func:`chain_jacobian`)
    """
    g = Geometry(geometry.dh, calibration.measurement_frame, geometry.tool)
    mask = np.zeros(N_FULL, bool)
    for n in set(names):
        if n in NAMES[:30] or (frame_measured and n in NAMES[30:36]):
            mask[NAMES.index(n)] = True
    T, Jm = Chain(robot, g).param_jacobian(q, mask)  # its columns do not depend on the mask
    cols = _rows(Jm)  # (k, 6, n)
    col = {NAMES[i]: c for c, i in enumerate(np.flatnonzero(mask))}
    tool = tool_sensitivity or {}
    R_fl = T[:, :3, :3] @ g.tool_matrix[:3, :3].T if tool else None

    def row(n):
        if n in tool:  # the tool fitted onto the reflectors moves with it
            d = np.asarray(tool[n], float)
            return np.ascontiguousarray(np.concatenate([R_fl @ d[:3], R_fl @ d[3:]], axis=1).T)
        return cols[col[n]] if n in col else None

    return T, row


def chain_jacobians(robot: RobotModel, calibration, geometry: Geometry, q: np.ndarray,
                    name_sets, frame_measured: bool, tool_sensitivity: dict | None):
    """:func:`chain_jacobian` over several parameter lists from one pass (:func:`chain_columns`):
    (T (n, 4, 4), [J (n, 6, len(names)) per list]), each J the same bytes as
    :func:`chain_jacobian` of its list."""
    sets = [list(names) for names in name_sets]
    T, row = chain_columns(robot, calibration, geometry, q, [n for s in sets for n in s],
                           frame_measured, tool_sensitivity)
    out = []
    for names in sets:
        J = np.zeros((len(T), 6, len(names)))
        for j, n in enumerate(names):
            r = row(n)
            if r is not None:
                J[:, :, j] = r.T
        out.append(J)
    return T, out


def chain_uncertainty(robot: RobotModel, calibration, geometry: Geometry, q: np.ndarray, *,
                      frame_measured: bool = False, tool_sensitivity: dict | None = None,
                      workpiece=None, axes: np.ndarray | None = None,
                      leaves_out=(), observe=None) -> TcpUncertainty | None:
    """Everything the compensated TCP depends on, propagated to its position on the part.

    ``S = J C J^T + S_w`` with ``C`` the calibration's whole parameter covariance (DH
    deviations, measurement frame, reflectors; Cramer-Rao at the estimated noise), ``J`` from
    :func:`chain_jacobian` (how the frames are tied decides which columns matter) and ``S_w`` the
    workpiece datum fit's own covariance (``workpiece.point_covariance(p_meas)``, e.g. a
    :class:`ofpcomp.compensation.UframeFit`); in the robot base frame like ``axes`` (n, 3).
    None when the calibration carries no covariance.

    ``observe``: an :class:`~ofpcomp.calibration._observability.Observer` fed with every chunk's
    Jacobian over its own parameter list, from the same pass (the observability check of the
    same joints without a second pass over the path).
    """
    found = parameter_covariance(calibration)
    if found is None:
        return None
    names, C = found
    q, axes = np.asarray(q, float), None if axes is None else np.asarray(axes, float)
    n = len(q)
    R = xyzwpr_to_matrix(calibration.measurement_frame)[:3, :3].T  # base_R_meas
    out = _empty(n, leaves_out=list(leaves_out))
    sigma = {"parameters": np.empty(n), **({} if workpiece is None else {"workpiece": np.empty(n)})}
    every = list(names) if observe is None else [*names, *observe.needed()]
    for sl in chunks(n, share=UNCERTAINTY_SHARE):  # the (k, 6, m) Jacobian of one chunk at a time
        T, row = chain_columns(robot, calibration, geometry, q[sl], every, frame_measured,
                               tool_sensitivity)
        if observe is not None:  # its columns, without a Jacobian array of its own
            observe.add_rows(row, len(T))
        m = len(T)
        J = np.zeros((len(names), 3, m))  # the position rows on the part, in names' order
        for j, name in enumerate(names):
            r = row(name)
            if r is not None:
                J[j] = r[:3]
        S = _propagate(J, C)
        del J
        sigma["parameters"][sl] = np.sqrt(np.maximum(S[0, 0] + S[1, 1] + S[2, 2], 0))
        if workpiece is not None:
            Sw = workpiece.point_covariance(T[:, :3, 3])
            sigma["workpiece"][sl] = np.sqrt(np.trace(Sw, axis1=1, axis2=2))
            S = S + 0.5 * (Sw + Sw.transpose(0, 2, 1)).transpose(1, 2, 0)
        S = _rotate(R, S)
        ax = -(T[:, :3, 2] @ R.T) if axes is None else axes[sl]
        _fill_rows(out, sl, S, ax.T)
    out.components = {k: float(np.mean(v)) for k, v in sigma.items()}
    return out


def path_uncertainty(robot: RobotModel, geometry: Geometry, q: np.ndarray, calibration,
                     axes: np.ndarray | None = None) -> TcpUncertainty | None:
    """:func:`tcp_uncertainty` from a calibration's covariance; None when it carries none (files
    written before the field existed, or a simulation's truth)."""
    found = dh_covariance(calibration)
    if found is None:
        return None
    return tcp_uncertainty(robot, geometry, q, *found, axes=axes)
