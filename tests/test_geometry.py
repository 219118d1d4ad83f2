"""The vectorised segment tests equal the scalar one, pair for pair (random and degenerate segments)."""
from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from markeropt.model.geometry import (any_segments_intersect, polygon_edges, polygon_is_simple, segments_intersect,
                                      segments_intersect_matrix)

# small integer coordinates make touching, collinear and overlapping segments common
coord = st.integers(-3, 3).map(float)
point = st.tuples(coord, coord)
segment = st.tuples(point, point)


@settings(max_examples=200, deadline=None)
@given(st.lists(segment, min_size=1, max_size=6), st.lists(segment, min_size=1, max_size=6))
def test_matrix_equals_the_scalar_test(ps, qs):
    p1, p2 = np.array([a for a, _ in ps]), np.array([b for _, b in ps])
    q1, q2 = np.array([a for a, _ in qs]), np.array([b for _, b in qs])
    want = np.array([[segments_intersect(a, b, c, d) for c, d in zip(q1, q2)] for a, b in zip(p1, p2)])
    np.testing.assert_array_equal(segments_intersect_matrix(p1, p2, q1, q2), want)
    assert any_segments_intersect(p1, p2, q1, q2, chunk=1) == bool(want.any())


def _simple_by_pairs(points) -> bool:
    """The O(n²) loop over edge pairs that polygon_is_simple replaced: the reference."""
    a, b = polygon_edges(points)
    n = len(a)
    for i in range(n):
        for j in range(i + 1, n):
            if j == i + 1 or (i == 0 and j == n - 1):
                continue
            if segments_intersect(a[i], b[i], a[j], b[j]):
                return False
    for i in range(n):
        u, v = b[i] - a[i], b[(i + 1) % n] - a[(i + 1) % n]
        if abs(u[0] * v[1] - u[1] * v[0]) <= 1e-9 * max(1.0, np.hypot(*u) * np.hypot(*v)) and float(u @ v) < 0:
            return False
    return True


@settings(max_examples=300, deadline=None)
@given(st.lists(point, min_size=3, max_size=8, unique=True))
def test_polygon_is_simple_equals_the_pairwise_loop(pts):
    assert polygon_is_simple(pts) == _simple_by_pairs(pts)


def test_a_bow_tie_is_not_simple_and_a_square_is():
    assert polygon_is_simple([(0, 0), (1, 0), (1, 1), (0, 1)])
    assert not polygon_is_simple([(0, 0), (1, 1), (1, 0), (0, 1)])
