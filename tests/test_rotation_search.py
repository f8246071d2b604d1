"""The tool-rotation search: samples by the path's geometry (not by index), judged steps only
between path neighbours, and the next candidate when the sampled winner blocks on the path."""

import dataclasses

import numpy as np
import pytest

import ofpcomp.compensation._compensate as comp
from ofpcomp.compensation import load_cell
from ofpcomp.demo import edge_strip
from ofpcomp.paths import RAPID, ToolPath


def index_even(positions, axes, max_points=100):
    """The samples the search took before: evenly spaced indices."""
    n = len(positions)
    return np.unique(np.linspace(0, n - 1, min(n, max_points)).round().astype(int))


def many_passes(single: ToolPath, start: int, passes: int = 99) -> tuple[ToolPath, np.ndarray]:
    """``passes`` back-and-forth sweeps over ``single`` starting at its point ``start``, plus one
    point: a length whose index-even samples all fall on the same place of the part."""
    m = len(single)
    period = np.roll(np.r_[np.arange(m), np.arange(m - 1, -1, -1)], -start)
    idx = np.r_[np.tile(period, passes), period[0]]
    return ToolPath(single.positions[idx], single.axes[idx]), idx


def blocking(pik):
    return [(i.kind, len(i.indices)) for i in pik.issues if i.blocking]


def test_many_passes_get_the_rotation_of_one_pass(robot, monkeypatch):
    cell = load_cell()
    single = edge_strip(200, name="ONE")
    multi, idx = many_passes(single, 100)
    assert np.array_equal(np.unique(idx[index_even(multi.positions, multi.axes)]), [100])
    one = comp.search_rotation(robot, single, cell)[0]
    got = comp.search_rotation(robot, multi, cell)[0]
    assert (got.tool_rotation_deg, got.branch) == (one.tool_rotation_deg, one.branch)
    assert not blocking(got)
    # the samples spread over the strip, not over the 39,601 indices
    sub = comp.rotation_samples(multi.positions, multi.axes)
    assert len(np.unique(idx[sub])) >= 90 and idx[sub].min() == 0 and idx[sub].max() == 199
    # what index-even samples chose: the best rotation at one place of the strip
    monkeypatch.setattr(comp, "rotation_samples", index_even)
    aliased = comp.search_rotation(robot, multi, cell)[0]
    assert aliased.tool_rotation_deg != one.tool_rotation_deg


def test_rotation_samples_are_spread_deterministic_and_bounded():
    rng = np.random.default_rng(3)
    p = rng.normal(0, 100, (5000, 3))
    a = rng.normal(size=(5000, 3))
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    sub = comp.rotation_samples(p, a, 60)
    assert len(sub) == 60 and np.array_equal(sub, np.unique(sub))
    assert np.array_equal(sub, comp.rotation_samples(p.copy(), a.copy(), 60))
    # the first and last points and the extremes of every coordinate are samples
    for i in (0, 4999, *p.argmin(0), *p.argmax(0), *a.argmin(0), *a.argmax(0)):
        assert i in sub
    assert np.array_equal(comp.rotation_samples(p[:40], a[:40], 60), np.arange(40))
    # farther apart than index-even samples: the largest gap to the nearest sample is smaller
    def gap(s):
        f = np.c_[p / 100, a]
        return max(np.linalg.norm(f[s][None] - f[i:i + 500, None], axis=2).min(1).max()
                   for i in range(0, 5000, 500))
    assert gap(sub) < gap(index_even(p, a, 60))


def test_sampled_steps_are_judged_between_path_neighbours_only():
    kind = np.zeros(10, np.int8)
    kind[6] = RAPID
    path = ToolPath(np.zeros((10, 3)), np.tile([0.0, 0.0, 1.0], (10, 1)), kind=kind)
    sub = np.array([0, 1, 4, 5, 6, 9])
    # judged: 0->1 and 4->5; not 1->4 or 6->9 (not neighbours) nor 5->6 (into a RAPID point)
    assert comp._link_sample(path, sub).tolist() == [True, False, True, False, True, True]
    assert comp._with_successors(np.array([0, 4, 9]), 10).tolist() == [0, 1, 4, 5, 9]


def test_a_sampled_winner_that_blocks_on_the_path_gives_way_to_the_next(robot, monkeypatch):
    """The search sees the first 60 points only; the J4 limit lowered to where the winner's J4
    goes on the rest of the strip (not on the samples): the winner blocks there, the next
    candidate (its wrist twin, J4 a half turn away) does not."""
    cell = load_cell()
    path = edge_strip(200, name="FB")
    monkeypatch.setattr(comp, "rotation_samples", lambda p, a, m=100: np.arange(0, 60, 3))
    upper = robot.upper.copy()
    upper[3] = np.deg2rad(-50.0)
    low_j4 = dataclasses.replace(robot, upper=upper)
    monkeypatch.setattr(comp, "ROTATION_TRIES", 1)
    winner = comp.search_rotation(low_j4, path, cell)[0]
    assert [k for k, _ in blocking(winner)] == ["limit"]
    J4 = np.rad2deg(low_j4.to_controller(winner.q)[:, 3])
    assert J4[:60].max() < -60.0 and J4[60:].max() > -51.0
    monkeypatch.setattr(comp, "ROTATION_TRIES", 2)
    second = comp.search_rotation(low_j4, path, cell)[0]
    assert (second.tool_rotation_deg, second.branch) != (winner.tool_rotation_deg, winner.branch)
    assert not blocking(second)
    monkeypatch.setattr(comp, "ROTATION_TRIES", 4)
    got = comp.search_rotation(low_j4, path, cell)[0]
    assert (got.tool_rotation_deg, got.branch) == (second.tool_rotation_deg, second.branch)
    assert np.array_equal(got.q, second.q)


def test_when_every_try_blocks_the_fewest_blocking_points_win(robot, monkeypatch):
    cell = load_cell()
    path = edge_strip(200, name="ALL")
    upper = robot.upper.copy()
    upper[1] = np.deg2rad(-80.0)  # J2 beyond its limit at every point, whatever the rotation
    stiff = dataclasses.replace(robot, upper=upper)
    tried = []
    real = comp.path_ik

    def counting(*args, **kwargs):
        tried.append(real(*args, **kwargs))
        return tried[-1]

    monkeypatch.setattr(comp, "path_ik", counting)
    got = comp.search_rotation(stiff, path, cell)[0]
    assert len(tried) == comp.ROTATION_TRIES

    def points(pik):
        return len(np.unique(np.concatenate([i.indices for i in pik.issues if i.blocking])))

    counts = [points(p) for p in tried]
    assert min(counts) > 0 and got is tried[counts.index(min(counts))]


@pytest.mark.parametrize("n", [150, 1000])
def test_the_search_is_deterministic(robot, n):
    cell = load_cell()
    path = edge_strip(n, name="DET")
    a, Ta = comp.search_rotation(robot, path, cell)
    b, Tb = comp.search_rotation(robot, path, cell)
    assert a.q.tobytes() == b.q.tobytes() and Ta.tobytes() == Tb.tobytes()
