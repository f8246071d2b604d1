"""``render_columns`` (the writers' records as byte matrices side by side) gives the text
``render_records`` gives with the ``fixed_strings`` / ``%d`` / ``%s`` strings, byte for byte."""

from __future__ import annotations

import numpy as np
import pytest

from ofpcomp.post._common import (Fixed, fixed_matrix, fixed_strings, render_columns,
    render_records)


def test_render_columns_is_render_records():
    rng = np.random.default_rng(5)
    n = 300
    v = rng.uniform(-2000, 2000, (n, 3)) * rng.choice([1e-7, 1e-3, 1, 1], (n, 3))
    v[:5] = [[0.0, -0.0, -1e-9], [0.5, -0.5, 99999.99999], [1e-5, -4e-5, 123.0],
             [-0.00004, 5e-6, -5e-6], [1e6, -1e6, 0.25]]
    ints = rng.integers(-1000, 10 ** 7, (n, 2))
    words = np.array(["", "LIN", "$VEL.CP = 0.040000\n"], dtype=object)[rng.integers(0, 3, n)]
    for d in (0, 1, 3, 4, 5, 8):
        tpl = "A%d={X %s,Y %s,Z %s} %s 100%% [%d,%d]\n"
        got = render_columns(tpl, [np.arange(1, n + 1), Fixed(v, d), words, ints])
        flat = fixed_strings(v, d)
        want = render_records(tpl, [np.arange(1, n + 1)] + [flat[j::3] for j in range(3)]
                              + [words, ints[:, 0], ints[:, 1]])
        assert got == want, d
    # one column at a time, a list of str for %s
    got = render_columns("%s;%s\n", [Fixed(v[:, 0], 4), list(words)])
    assert got == render_records("%s;%s\n", [fixed_strings(v[:, 0], 4), words])


def test_render_columns_past_the_integer_range_and_mismatch():
    v = np.array([1.5, 3e15, -2e20])       # beyond fixed_strings' integer path: % formatting
    assert fixed_matrix(v, 5) is None
    big = np.array([2 ** 62, -3, 0])
    got = render_columns("%s|%d\n", [Fixed(v, 5), big])
    assert got == render_records("%s|%d\n", [fixed_strings(v, 5), big])
    assert render_columns("x%dy\n", [np.zeros(0, np.int64)]) == ""
    with pytest.raises(ValueError):
        render_columns("%s %s\n", [Fixed(v, 2)])
    with pytest.raises(ValueError):
        render_columns("%s\n", [Fixed(v, 2), Fixed(v, 2)])
