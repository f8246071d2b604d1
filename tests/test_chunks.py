"""Long paths are processed in chunks (issue 15, item 14): the chunked stages give the same bytes
as the whole path at once. A small chunk size set by the test puts many chunk boundaries into
short paths, so the carried unwrap, the per-chunk branch scores and the steps across chunk
boundaries are exercised cheaply."""

import dataclasses

import numpy as np
import pytest

import ofpcomp.base._chunks as chunking
from ofpcomp.base import chunks
from ofpcomp.compensation import compensate_path, load_cell, make_targets, path_ik, unwrap_turns
from ofpcomp.compensation._compensate import (_ChunkedIK, _Evaluation, _candidates, _evaluate,
                                              _path_ik_whole, _unwrap_chunk)
from ofpcomp.demo import edge_strip
from ofpcomp.measurements import paper_truth
from ofpcomp.model import Geometry, solve_branches
from ofpcomp.model._kinematics import CHUNK as FK_CHUNK
from ofpcomp.paths import FEED, RAPID, ToolPath

SMALL = 7  # points per chunk in these tests; 40-point paths: 6 chunks, the last of 5 points


def _same(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


def test_chunks_cover_the_points_in_order():
    assert chunks(0, 3) == []
    assert chunks(7, 3) == [slice(0, 3), slice(3, 6), slice(6, 7)]
    assert chunks(5) == [slice(0, 5)]
    with pytest.raises(ValueError):
        chunks(5, 0)
    # chunks start where the forward kinematics starts its own: no 1-point product differs
    assert chunking.CHUNK_POINTS % FK_CHUNK == 0


def test_unwrap_in_chunks_is_numpys_unwrap():
    rng = np.random.default_rng(3)
    q = np.cumsum(rng.normal(0, 1.5, (3, 41, 6)), axis=1)  # steps across +-pi, all turns
    q[:, 17] = q[:, 16] + np.pi  # a step of exactly half a turn
    wrapped = (q + np.pi) % (2 * np.pi) - np.pi
    want = np.unwrap(wrapped, axis=-2)
    for size in (1, 2, SMALL, 41):
        carry, parts = None, []
        for sl in chunks(41, size):
            up, carry = _unwrap_chunk(wrapped[:, sl], carry)
            parts.append(up)
        assert _same(np.concatenate(parts, axis=1), want), size


def _hazardous_path(n=40):
    """An edge strip with a RAPID link, a tool axis that turns fast (a flip) in mid-path and
    points on both sides of chunk boundaries."""
    p = edge_strip(n)
    axes = p.axes.copy()
    axes[21:] = axes[21:] * [1, -1, 1] + [0, 0, 0.8]  # a sudden swing into point 21, a chunk start
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    kind = np.full(n, FEED)
    kind[12] = RAPID
    return ToolPath(p.positions, axes, kind=kind, name="HAZ")


@pytest.mark.parametrize("branch", ["auto", None])
@pytest.mark.parametrize("margin", [1.0, 60.0])  # 60 deg: limit issues at many points
def test_path_ik_in_chunks_is_the_whole_path_ik(robot, monkeypatch, branch, margin):
    cell = dataclasses.replace(load_cell(), limit_margin_deg=margin)
    path = _hazardous_path()
    T = make_targets(path, cell)
    cutting = np.asarray(path.kind) != RAPID
    g = Geometry(tool=cell.utool_geometry_rad)
    b = "auto" if branch == "auto" else 3  # one candidate: the chosen branch solved only
    whole = _path_ik_whole(robot, T, cell, g, _candidates(cell, b), ~cutting)
    monkeypatch.setattr(chunking, "CHUNK_POINTS", SMALL)
    part = path_ik(robot, T, cell, branch=b, cutting=cutting)
    assert part.branch == whole.branch
    for f in ("q", "limit_margin", "singularity"):
        assert _same(getattr(part, f), getattr(whole, f)), f
    kinds = [(i.kind, i.indices.tolist(), i.message) for i in part.issues]
    assert kinds == [(i.kind, i.indices.tolist(), i.message) for i in whole.issues]
    assert any(k == "jump" for k, _, _ in kinds)  # the test can fail: there are hazards
    if margin > 1:
        assert any(k == "limit" for k, _, _ in kinds)


@pytest.mark.parametrize("search", [True, False])
def test_compensation_in_chunks_is_the_whole_compensation(robot, monkeypatch, search):
    cell = dataclasses.replace(load_cell(), rotation_search=search)
    path = edge_strip(40)
    dev = Geometry(paper_truth().dh)
    jobs = []
    for size in (10**9, SMALL):
        monkeypatch.setattr(chunking, "CHUNK_POINTS", size)
        jobs.append(compensate_path(robot, path, cell, dev))
    a, b = jobs
    assert _same(a.nominal.q, b.nominal.q) and a.nominal.branch == b.nominal.branch
    for f in ("q", "position_residual", "rotation_residual", "iterations"):
        assert _same(getattr(a.compensation, f), getattr(b.compensation, f)), f
    for d in ("uncompensated", "compensated"):
        for f in ("vector", "norm", "normal", "tangential", "angle_deg"):
            assert _same(getattr(getattr(a, d), f), getattr(getattr(b, d), f)), (d, f)


def test_branch_scores_in_chunks_are_the_whole_paths(robot, monkeypatch):
    """Every candidate's score parts (counts and minima over the points, the steps across chunk
    boundaries included), not only the winner."""
    cell = load_cell()
    path = _hazardous_path()
    T = make_targets(path, cell)
    link = np.asarray(path.kind) == RAPID
    g = Geometry(tool=cell.utool_geometry_rad)
    cand = list(range(8))
    br = solve_branches(robot, T, g, branches=cand)
    q = unwrap_turns(robot, np.moveaxis(br.q[:, cand], 1, 0))
    whole = _evaluate(robot, q, br.reachable[:, cand].T, br.wrist_centre[None], cell, link).parts()
    monkeypatch.setattr(chunking, "CHUNK_POINTS", SMALL)
    ik = _ChunkedIK(robot, T, g, cell, link)
    total = None
    for _, _, ev in ik._judged(cand, ik._turns(cand)):
        total = ev.parts() if total is None else _Evaluation.add_parts(total, ev.parts())
    assert all(_same(a, b) for a, b in zip(total, whole))
    assert whole[2].min() > 0  # the swing into point 21 (a chunk start) is a jump everywhere


def test_deviation_in_chunks_is_the_whole_paths(robot, monkeypatch):
    from ofpcomp.compensation import deviation, fk_deviation
    from ofpcomp.compensation._deviation import fk_deviations
    from ofpcomp.model import Chain

    rng = np.random.default_rng(5)
    chain = Chain(robot, Geometry(paper_truth().dh))
    q = rng.uniform(-1, 1, (40, 6))
    q2 = q + rng.normal(0, 1e-3, q.shape)
    axes = rng.normal(size=(40, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    T = chain.fk(q)
    monkeypatch.setattr(chunking, "CHUNK_POINTS", SMALL)
    for target in (T, q):  # poses, or joints whose poses are the targets
        for ax in (axes, None):
            want, got = deviation(T, chain.fk(q2), ax), fk_deviation(chain, q2, target, ax)
            for f in ("vector", "norm", "normal", "tangential", "angle_deg"):
                assert _same(getattr(got, f), getattr(want, f)), f
    # several joint sets in one pass (the read-back: written joints and their float32 copy)
    q3 = q - rng.normal(0, 1e-3, q.shape)
    for to_model in (None, np.rad2deg):
        sets = [q2, q3] if to_model is None else [np.deg2rad(q2), np.deg2rad(q3)]
        got = fk_deviations(chain, sets, q, axes, to_model)
        for g, qs in zip(got, (q2, q3)):
            want = deviation(T, chain.fk(qs if to_model is None else to_model(np.deg2rad(qs))),
                             axes)
            for f in ("vector", "norm", "normal", "tangential", "angle_deg"):
                assert _same(getattr(g, f), getattr(want, f)), f


@pytest.mark.parametrize("fmt,suffix", [("fanuc-ls", ".ls"), ("kuka-krl", ".src"),
                                        ("abb-rapid", ".mod"), ("csv", ".csv")])
def test_programs_written_in_pieces(robot, monkeypatch, tmp_path, fmt, suffix):
    """Sub-programs are made when written and CSV rows chunk by chunk: the same files, and line
    counts that are the files' own."""
    from ofpcomp.compensation import program_spec, write_checked_program

    job = compensate_path(robot, edge_strip(40), load_cell(), Geometry(paper_truth().dh))
    spec = dataclasses.replace(program_spec(job, name="big"), max_lines=30)
    files = []
    for size in (10**9, SMALL):
        monkeypatch.setattr(chunking, "CHUNK_POINTS", size)
        out = tmp_path / str(size)
        w = write_checked_program(job, fmt, out / f"BIG{suffix}", spec=spec, allow=True,
                                  any_brand=True).written
        texts = [p.read_bytes() for p in w.paths]
        assert w.line_counts == [t.count(b"\n") for t in texts]
        files.append(dict(zip([p.name for p in w.paths], texts)))
    assert files[0] == files[1]
    assert fmt == "csv" or len(files[0]) > 2  # split: sub-programs made lazily


def test_csv_program_read_in_chunks(robot, monkeypatch, tmp_path):
    from ofpcomp.compensation import program_spec, write_checked_program
    from ofpcomp.post import read_program

    job = compensate_path(robot, edge_strip(40), load_cell(), Geometry(paper_truth().dh))
    out = tmp_path / "big.csv"
    write_checked_program(job, "csv", out, spec=program_spec(job, name="big"), allow=True)
    reads = []
    for size in (10**9, SMALL):
        monkeypatch.setattr(chunking, "CHUNK_POINTS", size)
        reads.append(read_program(out, "csv"))
    a, b = reads
    for f in ("joints_deg", "targets_xyzwpr", "source_line"):
        assert _same(getattr(a, f), getattr(b, f)), f
    assert a.targets_xyzwpr.shape == (40, 6)


def test_solver_deviations_are_fk_deviations(robot, monkeypatch):
    """compensate_joints(axes=...) takes the seed's and the solution's deviations from the
    chord steps' own poses: the same bytes as fk_deviation of those joints through the
    identified chain, also for points the chord steps leave to full Newton (far seeds, an
    unreachable target) and in 7-point chunks."""
    from ofpcomp.compensation import compensate_joints, fk_deviation
    from ofpcomp.model import Chain

    rng = np.random.default_rng(12)
    dev = Geometry(paper_truth().dh)
    chain = Chain(robot, dev)
    q_true = rng.uniform(-0.8, 0.8, (30, 6))
    T = chain.fk(q_true)
    T[4, :3, 3] += 5000.0                                  # unreachable
    seed = q_true + rng.normal(0, 1e-3, q_true.shape)
    seed[9] += 0.4                                         # too far for the frozen Jacobian
    axes = rng.normal(size=(30, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    monkeypatch.setattr(chunking, "CHUNK_POINTS", SMALL)
    comp = compensate_joints(robot, T, seed, dev, axes=axes)
    assert comp.iterations[9] > comp.iterations[0] and comp.issues       # the paths are taken
    plain = compensate_joints(robot, T, seed, dev)
    assert plain.deviations is None and _same(plain.q, comp.q)
    for got, q in zip(comp.deviations, (seed, comp.q)):
        want = fk_deviation(chain, q, T, axes)
        for f in ("vector", "norm", "normal", "tangential", "angle_deg"):
            assert _same(getattr(got, f), getattr(want, f)), f


def test_program_spec_makes_targets_only_for_the_formats_that_write_them(robot, tmp_path):
    from ofpcomp.compensation import program_spec, write_checked_program
    from ofpcomp.post import read_program

    job = compensate_path(robot, edge_strip(12), load_cell(), Geometry(paper_truth().dh))
    whole = program_spec(job)
    assert program_spec(job, fmt="fanuc-ls").targets_xyzwpr is None
    assert _same(program_spec(job, fmt="csv").targets_xyzwpr, whole.targets_xyzwpr)
    cp = write_checked_program(job, "csv", tmp_path / "p.csv", allow=True)   # default spec
    assert read_program(cp.written.paths[0]).targets_xyzwpr.shape == (12, 6)


def test_release_freed_memory_finds_glibc_malloc_trim():
    """On glibc the heap trim is really called (not a silent no-op); elsewhere it is one."""
    import platform
    import ofpcomp.base._chunks as chunking
    from ofpcomp.base import release_freed_memory
    release_freed_memory()
    release_freed_memory()
    if platform.system() == "Linux" and platform.libc_ver()[0] == "glibc":
        assert chunking._TRIM[0] is not None


def test_release_freed_memory_collects_reference_cycles():
    """A cycle that holds arrays (a reader's walkers, which call each other, hold its modules)
    is freed by the release even while the collector would not have run yet."""
    import gc
    import weakref
    from ofpcomp.base import release_freed_memory

    class Node:
        pass

    was = gc.isenabled()
    gc.disable()
    try:
        a, b = Node(), Node()
        a.other, b.other, a.data = b, a, np.zeros(1000)
        alive = weakref.ref(a)
        del a, b
        assert alive() is not None       # only a collection frees a cycle
        release_freed_memory()
        assert alive() is None
    finally:
        if was:
            gc.enable()


def test_release_freed_memory_is_a_no_op_without_malloc_trim(monkeypatch):
    """Where the process has no C-library handle (Windows: ``CDLL(None)`` is a TypeError) or no
    ``malloc_trim`` (macOS, musl), the trim is a no-op, not an error."""
    import ctypes
    import ofpcomp.base._chunks as chunking

    class NoTrim:
        def __init__(self, name):
            if name is None and error is TypeError:
                raise TypeError("LoadLibrary() argument 1 must be str, not None")

    for error in (TypeError, AttributeError):
        monkeypatch.setattr(chunking, "_TRIM", [])
        monkeypatch.setattr(ctypes, "CDLL", NoTrim)
        chunking.release_freed_memory()
        assert chunking._TRIM == [None]
