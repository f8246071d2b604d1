"""Deviation of a reached path from the theoretical one, split the way a grinder feels it.

For every point: the position deviation vector ``d = reached - target`` (mm), its norm, its
component along the tool axis (the depth-of-cut error: positive = the tool stands off the
surface, negative = it digs in) and the part across the tool axis (misplacement on the
surface), plus the orientation error of the tool (deg).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ofpcomp.base import chunks, rotation_angle, rotation_angle_rows


@dataclass
class Deviation:
    """Per-point deviations of one path.

    Attributes
    ----------
    vector
        (n, 3) mm, reached - target, in the frame the poses are given in.
    norm, normal, tangential
        (n,) mm: |d|, d . axis (signed), |d - (d . axis) axis|.
    angle_deg
        (n,) deg, tool orientation error.
    """

    vector: np.ndarray
    norm: np.ndarray
    normal: np.ndarray
    tangential: np.ndarray
    angle_deg: np.ndarray

    @classmethod
    def empty(cls, n: int) -> Deviation:
        """Room for n points, filled chunk by chunk with :meth:`put`."""
        return cls(np.empty((n, 3)), np.empty(n), np.empty(n), np.empty(n), np.empty(n))

    def put(self, sl: slice, part: Deviation) -> None:
        """Store ``part``, the deviations of the points ``sl``."""
        for f in ("vector", "norm", "normal", "tangential", "angle_deg"):
            getattr(self, f)[sl] = getattr(part, f)

    def stats(self, tolerance_mm: float | None = None, listed: int | None = None) -> dict:
        """Summary figures (mm, deg) and, with a tolerance, the points beyond it:
        ``beyond_tolerance`` their 0-based indices, ascending; with ``listed`` at most that many
        (the largest deviations: :func:`worst_points`), ``beyond_tolerance_count`` how many
        there are and ``beyond_tolerance_complete`` whether all are listed."""
        def s(v):
            v = np.asarray(v, float)
            if v.size == 0:
                return {"mean": 0.0, "median": 0.0, "p95": 0.0, "max": 0.0}
            return {"mean": float(v.mean()), "median": float(np.median(v)),
                    "p95": float(np.percentile(v, 95)), "max": float(v.max())}

        n, a = s(self.norm), s(self.angle_deg)
        out = {
            "points": int(len(self.norm)),
            "mean_mm": n["mean"], "median_mm": n["median"], "p95_mm": n["p95"], "max_mm": n["max"],
            "rms_mm": float(np.sqrt(np.mean(self.norm**2))) if len(self.norm) else 0.0,
            "normal_max_mm": float(np.abs(self.normal).max()) if len(self.norm) else 0.0,
            "normal_mean_mm": float(self.normal.mean()) if len(self.norm) else 0.0,
            "tangential_max_mm": float(self.tangential.max()) if len(self.norm) else 0.0,
            "tangential_mean_mm": float(self.tangential.mean()) if len(self.norm) else 0.0,
            "angle_mean_deg": a["mean"], "angle_max_deg": a["max"],
        }
        if tolerance_mm is not None:
            out["tolerance_mm"] = float(tolerance_mm)
            beyond = np.flatnonzero(self.norm > tolerance_mm)
            if listed is None:
                out["beyond_tolerance"] = beyond.tolist()
            else:
                shown = worst_points(beyond, self.norm[beyond], listed)
                out["beyond_tolerance_count"] = int(len(beyond))
                out["beyond_tolerance"] = shown.tolist()
                out["beyond_tolerance_complete"] = len(shown) == len(beyond)
        return out


def worst_points(indices: np.ndarray, size: np.ndarray, listed: int) -> np.ndarray:
    """The at most ``listed`` of ``indices`` (k,) with the largest ``size`` (k,) (ties: the
    first), ascending; all of them when they are that few."""
    indices = np.asarray(indices)
    if len(indices) <= listed:
        return indices
    if listed <= 0:
        return indices[:0]
    keep = np.argsort(-np.asarray(size, float), kind="stable")[:listed]
    return np.sort(indices[keep])


def index_runs(indices: np.ndarray) -> np.ndarray:
    """(r, 2) ``[first, last]`` (inclusive) of the runs of consecutive values in ascending
    ``indices`` (k,): the same set, as long as its runs are."""
    indices = np.asarray(indices, np.int64)
    if not len(indices):
        return np.empty((0, 2), np.int64)
    cut = np.flatnonzero(np.diff(indices) != 1)
    return np.column_stack([indices[np.r_[0, cut + 1]], indices[np.r_[cut, len(indices) - 1]]])


def deviation(T_target: np.ndarray, T_reached: np.ndarray, axes: np.ndarray | None = None, *,
              angle: np.ndarray | None = None) -> Deviation:
    """Deviation of reached poses from targets.

    Parameters
    ----------
    T_target, T_reached
        (n, 4, 4) poses in one frame.
    axes
        (n, 3) unit tool axes (tip -> spindle) in that frame; default ``-z`` of the targets.
    angle
        (n,) rad, the rotation angle between the two when the caller has it
        (:func:`ofpcomp.base.rotation_angle` of either order: the same bytes).
    """
    d = T_reached[:, :3, 3] - T_target[:, :3, 3]
    ax = -T_target[:, :3, 2] if axes is None else np.asarray(axes, float)
    if angle is None:
        angle = rotation_angle(T_target[:, :3, :3], T_reached[:, :3, :3])
    return _split(d, ax, angle)


def deviation_rows(target_rows: np.ndarray, reached_rows: np.ndarray,
                   axes: np.ndarray) -> Deviation:
    """:func:`deviation` of poses given as their rows ``[R | p]`` (3, 4, n) (the compensation's
    chord steps hold them so), with the (n, 3) tool axes; the same bytes."""
    d = np.ascontiguousarray((reached_rows[:, 3] - target_rows[:, 3]).T)
    return _split(d, np.asarray(axes, float),
                  rotation_angle_rows(target_rows[:, :3], reached_rows[:, :3]))


def _split(d: np.ndarray, ax: np.ndarray, angle: np.ndarray) -> Deviation:
    """The :class:`Deviation` of position deviations ``d`` (n, 3) along and across the tool
    axes ``ax`` (n, 3), with the orientation errors ``angle`` (n,) rad."""
    normal = np.einsum("ij,ij->i", d, ax)
    tang = np.linalg.norm(d - normal[:, None] * ax, axis=1)
    return Deviation(d, np.linalg.norm(d, axis=1), normal, tang, np.rad2deg(angle))


def fk_deviation(chain, q_reached: np.ndarray, target: np.ndarray,
                 axes: np.ndarray | None = None, to_model=None) -> Deviation:
    """:func:`deviation` of where joints put the tool, chunk by chunk (no whole-path poses).

    Parameters
    ----------
    chain
        :class:`ofpcomp.model.Chain` the joints run through.
    q_reached
        (n, 6) model joints (rad).
    target
        (n, 4, 4) target poses, or (n, 6) joints whose poses through ``chain`` are the targets.
    axes
        (n, 3) unit tool axes, as for :func:`deviation`.
    to_model
        Optional: turns a chunk of ``q_reached`` (m, 6) into model joints first (controller
        degrees read back from a program), so no whole-path copy of them is made.

    The same bytes as ``deviation(target, chain.fk(q_reached), axes)``: every point is computed
    on its own, in chunks of :data:`ofpcomp.base.CHUNK_POINTS` (where the forward kinematics
    starts its own chunks).
    """
    return fk_deviations(chain, [q_reached], target, axes, to_model)[0]


def fk_deviations(chain, reached: list[np.ndarray], target: np.ndarray,
                  axes: np.ndarray | None = None, to_model=None) -> list[Deviation]:
    """:func:`fk_deviation` of several sets of joints (each (n, 6)) against one target in one
    pass: the target's poses (when given as joints) computed once per chunk, not once per set
    (the read-back: the written joints and their float32 copy against the solved joints). Each
    result the same bytes as :func:`fk_deviation` of its set."""
    n = len(reached[0])
    poses = np.ndim(target) == 3
    out = [Deviation.empty(n) for _ in reached]
    for sl in chunks(n):
        T_target = target[sl] if poses else chain.fk(target[sl])
        for q_set, o in zip(reached, out):
            q = q_set[sl] if to_model is None else to_model(q_set[sl])
            o.put(sl, deviation(T_target, chain.fk(q), None if axes is None else axes[sl]))
    return out
