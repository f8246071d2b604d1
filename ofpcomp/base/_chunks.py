"""Whole-path work in chunks of points, so a long path's temporaries stay bounded.

A 1,000,000-point path held whole in every temporary of the IK, the compensation and the
read-back needs about 1.8 GB; processed :data:`CHUNK_POINTS` points at a time the temporaries
are those of one chunk and only the per-point results are whole-path arrays (issue 15, item 14;
``benchmarks/memory.py``). Every chunked stage computes each point exactly as the whole-path
stage did (the work is per point, or carried across chunk boundaries), so the results are the
same bytes for any chunk size - ``tests/test_chunks.py`` holds them to that.
"""

from __future__ import annotations

import gc

#: points processed at once by the chunked whole-path stages: about 50,000, which keeps the
#: largest temporaries (the 8 IK branches of a chunk, the Jacobians of the compensation) near
#: 100 MB and is large enough that the per-chunk Python overhead is lost in the numpy work.
#: A multiple of the forward kinematics' own chunk (8192 points, ``ofpcomp.model`` streams its
#: link products in those): every chunk then starts where a whole-path pass starts one of its
#: own, so no product of the chunked run meets other points than in the whole-path run (BLAS
#: rounds a product of one point, a matrix-vector product, differently from a column of a
#: matrix product). Read at call time: tests set a small value to exercise the chunk
#: boundaries on short paths.
CHUNK_POINTS = 6 * 8192


def chunks(n: int, size: int | None = None, *, share: int = 1,
           most: int | None = None) -> list[slice]:
    """Slices covering ``range(n)`` in order, each at most ``size`` (default
    :data:`CHUNK_POINTS` // ``share``, at least 1; at most ``most`` when given) long; none for
    ``n == 0``.

    ``share``: a stage whose per-point temporaries are several times those the default chunk
    was sized for (a parameter Jacobian of (6, 42) per point, the link frames of the torque
    model) takes a share of it; 6 gives the forward kinematics' own chunk, so the products
    still start where a whole-path pass starts its own."""
    size = int(max(CHUNK_POINTS // int(share), 1) if size is None else size)
    size = size if most is None else min(size, int(most))
    if size < 1:
        raise ValueError(f"chunk size must be >= 1, got {size}")
    return [slice(s, min(s + size, n)) for s in range(0, n, size)]


_TRIM: list = []


def release_freed_memory() -> None:
    """Give the pages the C heap holds free back to the system (glibc's ``malloc_trim(0)``); a
    no-op where the C library has no such call.

    A long program read or written makes millions of small objects (lines, number texts); once
    freed, glibc keeps their pages in its heap, pinned by the arrays allocated among them - at
    1,000,000 points about 300 MB of resident memory that holds nothing (measured on the KRL
    read-back: 630 MB resident for 334 MB of arrays, 370 MB after the trim). The stages that
    make them call this when done (:func:`ofpcomp.compensation.write_checked_program`); it
    frees nothing that is in use and changes no result.

    Unreachable reference cycles are collected first (:func:`gc.collect`): the readers' nested
    routine walkers (``run`` and ``statement`` call each other) are a cycle that holds every
    module read - its arrays, codes and lines - until the garbage collector's oldest
    generation runs, which a long read seldom triggers (a 1,000,000-point RAPID read: 286 MB
    resident after the trim, 165 MB after the collection; ~10 ms)."""
    gc.collect()
    if not _TRIM:
        import ctypes
        try:  # the process's own symbols: the C library it runs on (Windows: no such handle,
            # a TypeError; macOS and musl: no malloc_trim, an AttributeError)
            _TRIM.append(ctypes.CDLL(None).malloc_trim)
        except (OSError, AttributeError, TypeError):
            _TRIM.append(None)
    if _TRIM[0] is not None:
        _TRIM[0](0)
