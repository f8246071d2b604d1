"""Does a compensated TCP depend on something the calibration could not identify?

A parameter the identification fixed as *dependent* is a direction ``v`` of the calibration's
parameter vector along which the measured reflector positions do not move at all: moving the
fixed parameter by one unit and the others by the coefficients the analysis found (a gauge of
the measurement: ``dtheta1``/``dd1`` against a fitted tracker frame, ``dtheta6``/``dd6``/``da6``/
``dalpha6`` against fitted reflectors, ``dd2``/``dd3`` of parallel joints). The data cannot tell
where along ``v`` the truth is. A compensated TCP is safe only if it does not move along ``v``
either; it does when the frames of the cell are not tied to what the tracker saw - a workpiece
frame given in the robot base frame, a TCP given on the flange (docs/cell.md).

:func:`unobservable` recomputes every ``v`` exactly at the identified solution on a generic set
of configurations (least squares of the fixed column on the identified ones), confirms it leaves
the reflectors still, and measures how far it moves the compensated TCP
(:func:`~ofpcomp.calibration._uncertainty.chain_jacobian`) along the path.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ofpcomp.base import POLICY, chunks
from ofpcomp.model import N_FULL, NAMES, Chain, Geometry, RobotModel
from ofpcomp.calibration._uncertainty import UNCERTAINTY_SHARE, chain_columns
from ofpcomp.model import UNITS

#: TCP motion (mm per 1 mm or 1 mrad of the fixed parameter) above which the TCP depends on it
EFFECT_TOL_MM = POLICY.unobservable_mm
#: tool-axis turn (rad per 1 mm or 1 mrad) above which the TCP's orientation depends on it
EFFECT_TOL_RAD = POLICY.unobservable_rad
#: reflector motion along ``v`` relative to the fixed column's own: below it, ``v`` is a gauge
GAUGE_RTOL = POLICY.gauge_rtol
_N_REF, _SEED = 40, 20261217
#: parameters of the last link: a direction among them alone is what one reflector (or
#: reflectors on the flange axis) cannot see
_LAST_LINK = ("dtheta6", "dd6", "da6", "dalpha6", "dbeta6")


@dataclass
class Unobservable:
    """One unidentifiable direction the compensated TCP depends on.

    Attributes
    ----------
    name : the fixed parameter
    effect_mm : largest TCP motion along the path per 1 mm / 1 mrad of it
    effect_mrad : largest turn of the TCP frame per 1 mm / 1 mrad of it
    absorbed_by : ``"frame"`` (the tracker frame took it), ``"reflectors"`` or ``"robot"``
    remedy : what closes the chain
    """

    name: str
    effect_mm: float
    effect_mrad: float
    absorbed_by: str
    remedy: str


def _layout(calibration):
    """(names, values, identified) of the calibration's geometric parameter vector, or None."""
    par = (getattr(calibration, "extra", {}) or {}).get("parameters")
    if not isinstance(par, dict) or "names" not in par or "identified" not in par:
        return None
    names = [n for n in par["names"] if n in NAMES[:36] or n.startswith("target")]
    k = len(names)
    ids = list(calibration.targets)
    values = np.r_[calibration.deviations.reshape(-1), calibration.measurement_frame,
                   np.concatenate([calibration.targets[i] for i in ids])]
    if len(values) != k:
        return None
    return names, values, np.asarray(par["identified"][:k], bool), ids


def _measurement_jacobian(robot: RobotModel, calibration, ids, k: int) -> np.ndarray:
    """(3 m K, k) Jacobian of the reflector positions over the calibration's parameters on a
    generic set of configurations (every reflector at every one)."""
    q = robot.random_joints(_N_REF, np.random.default_rng(_SEED), margin=0.05)
    mask = np.zeros(N_FULL, bool)
    mask[:39] = True
    blocks = []
    for j, t in enumerate(ids):
        g = Geometry(calibration.deviations, calibration.measurement_frame,
                     np.r_[calibration.targets[t], 0, 0, 0])
        _, J = Chain(robot, g).param_jacobian(q, mask)  # (m, 6, 39)
        full = np.zeros((len(q), 3, k))
        full[:, :, :36] = J[:, :3, :36]
        full[:, :, 36 + 3 * j:39 + 3 * j] = J[:, :3, 36:39]
        blocks.append(full.reshape(-1, k))
    return np.vstack(blocks)


def unobservable(robot: RobotModel, calibration, geometry: Geometry, q: np.ndarray, *,
                 frame_measured: bool, tool_sensitivity: dict | None) -> tuple[list, list]:
    """The fixed directions the compensated TCP at joints ``q`` (n, 6) depends on.

    Returns
    -------
    blocking : list of :class:`Unobservable` (gauges of the measurement the TCP moves along)
    weak : names of parameters fixed for this pose set or the noise (not gauges: the TCP feels
        whatever deviation they have; plan better-spread poses)
    """
    obs = observer(robot, calibration)
    if obs is None:
        return [], []
    q = np.asarray(q, float)
    for sl in chunks(len(q), share=UNCERTAINTY_SHARE):  # one chunk's Jacobian pass at a time
        T, row = chain_columns(robot, calibration, geometry, q[sl], obs.needed(), frame_measured,
                               tool_sensitivity)
        obs.add_rows(row, len(T))
    return obs.result()


def observer(robot: RobotModel, calibration) -> "Observer | None":
    """The calibration's fixed directions, ready to be measured along a path chunk by chunk
    (:meth:`Observer.add`); None when it fixed none (or carries no parameter layout)."""
    lay = _layout(calibration)
    fixed = [f for f in (getattr(calibration, "identifiability", {}) or {}).get("fixed", [])
             if isinstance(f, dict) and f.get("name")]
    if lay is None or not fixed:
        return None
    names, _, identified, ids = lay
    k = len(names)
    Jm = _measurement_jacobian(robot, calibration, ids, k)
    free = np.flatnonzero(identified)
    # the fixed parameters' directions v (k,) and whether each is a gauge of the measurement
    found = []
    for f in fixed:
        name = f["name"]
        if name not in names:
            continue
        i = names.index(name)
        coef, *_ = np.linalg.lstsq(Jm[:, free], Jm[:, i], rcond=None)
        v = np.zeros(k)
        v[i] = 1.0
        v[free] -= coef
        gauge = np.linalg.norm(Jm @ v) <= GAUGE_RTOL * max(np.linalg.norm(Jm[:, i]), 1e-300)
        found.append((name, i, v, f.get("reason") != "noise" and gauge))
    return Observer(names, found) if found else None


class Observer:
    """How far a calibration's fixed directions move the TCP along a path, as maxima over the
    chunks of its chain Jacobian (:func:`~ofpcomp.calibration._uncertainty.chain_columns` over
    :meth:`needed`; :func:`~ofpcomp.calibration._uncertainty.chain_uncertainty` can feed it from
    its own pass). The maxima do not depend on how the path is cut."""

    def __init__(self, names: list, found: list):
        #: the calibration's parameter layout the Jacobians are over
        self.names = names
        self._found = found  # (name, column, direction v (k,), gauge)
        self._column = np.zeros((len(found), 2))  # the fixed column alone: position, rotation
        self._along = np.zeros((len(found), 2))  # along v: |position|, |rotation| (gauges)

    def needed(self) -> list:
        """The parameters whose columns :meth:`add_rows` reads: the fixed ones, and for a gauge
        every parameter its direction moves."""
        want = {self.names[i] for _, i, _, _ in self._found}
        for _, _, v, gauge in self._found:
            if gauge:
                want.update(n for n, vk in zip(self.names, v) if vk)
        return [n for n in self.names if n in want]

    def add(self, Jt: np.ndarray) -> None:
        """Take in one chunk's (m, 6, len(names)) chain Jacobian."""
        self.add_rows(lambda n: np.ascontiguousarray(Jt[:, :, self.names.index(n)].T), len(Jt))

    def add_rows(self, row, m: int) -> None:
        """Take in one chunk of ``m`` points by its columns: ``row(name)`` -> (6, m) rows
        [dp; dphi] of that parameter's column, or None for a zero column
        (:func:`~ofpcomp.calibration._uncertainty.chain_columns`)."""
        if not m:
            return
        zero = np.zeros((6, m))
        C = np.stack([zero if (c := row(self.names[i])) is None else c
                      for _, i, _, _ in self._found])  # (f, 6, m)
        self._column = np.maximum(self._column, np.stack([np.abs(C[:, :3]).max(axis=(1, 2)),
                                                          np.abs(C[:, 3:]).max(axis=(1, 2))],
                                                         axis=1))
        for j, (_, _, v, gauge) in enumerate(self._found):
            if not gauge:  # only its own column counts (result)
                continue
            move = np.zeros((6, m))  # J @ v, column by column in the names' order
            for name, vk in zip(self.names, v):
                c = row(name) if vk else None
                if c is not None:
                    move += vk * c
            sq = move * move
            self._along[j] = np.maximum(self._along[j],
                                        (np.sqrt(sq[0] + sq[1] + sq[2]).max(),
                                         np.sqrt(sq[3] + sq[4] + sq[5]).max()))

    def result(self) -> tuple[list, list]:
        """(blocking, weak) of the points taken in, as :func:`unobservable` returns them."""
        names = self.names
        scale = np.array([1e-3 if _unit(n) == "rad" else 1.0 for n in names])
        blocking, weak = [], []
        for j, (name, i, v, gauge) in enumerate(self._found):
            unit = scale[i]
            if not gauge:
                if (self._column[j, 0] * unit > EFFECT_TOL_MM
                        or self._column[j, 1] * unit > EFFECT_TOL_RAD):
                    weak.append(name)
                continue
            effect = float(self._along[j, 0]) * unit
            turn = float(self._along[j, 1]) * unit
            if effect <= EFFECT_TOL_MM and turn <= EFFECT_TOL_RAD:
                continue
            blocking.append(_blocking(names, name, i, v, scale, effect, turn * 1e3))
        return blocking, weak


def _blocking(names, name, i, v, scale, effect, turn) -> Unobservable:
    """The :class:`Unobservable` of gauge ``v`` of parameter ``name`` (column ``i``): what
    absorbed it decides the remedy. ``turn`` in mrad."""
    big = np.abs(v) * scale[i] / scale  # the others' motion in their units per unit of it
    big[i] = 0.0
    on_frame = big[30:36].max() > 1e-3
    on_target = big[36:].max(initial=0.0) > 1e-3
    if on_frame:
        return Unobservable(name, effect, turn, "frame", "--uframe-points (the workpiece datum "
                            "points measured by the tracker)")
    if on_target:
        return Unobservable(name, effect, turn, "reflectors", "--utool-points (the tool's CAD "
                            "file with the reflector nests and the TCP)")
    if all(names[j] in _LAST_LINK for j in np.flatnonzero(big > 1e-3)):
        return Unobservable(name, effect, turn, "reflectors", "three reflectors off the flange "
                            "axis in the calibration (they see the whole flange frame)")
    return Unobservable(name, effect, turn, "robot", "more and better-spread calibration poses "
                        "(ofpcomp plan-poses)")


def _unit(name: str) -> str:
    return UNITS[NAMES.index(name)] if name in NAMES else "mm"


def describe_unobservable(blocking: list) -> str:
    """One sentence naming the parameters and, for each group, the remedy."""
    what = {"frame": "the fitted tracker frame absorbed", "reflectors": "the reflectors absorbed",
            "robot": "the poses did not determine"}
    parts = []
    for remedy in dict.fromkeys(b.remedy for b in blocking):
        sel = [b for b in blocking if b.remedy == remedy]
        mm, mrad = max(b.effect_mm for b in sel), max(b.effect_mrad for b in sel)
        parts.append(f"{what[sel[0].absorbed_by]} {', '.join(b.name for b in sel)} (each mm or "
                     f"mrad of them moves the TCP up to {mm:.3g} mm and turns it {mrad:.3g} "
                     f"mrad): give {remedy}")
    return "; ".join(parts)
