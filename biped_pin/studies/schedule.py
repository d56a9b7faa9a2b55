"""Which solved neighbour warm-starts each point: a coarse-to-fine order of levels.

Points get a *level*: along each grid or list axis the middle value is level 0, the two ends
level 1, then the midpoints of the intervals left, level by level (bisection); the random
samples get level ceil(log2(i + 1)) by sample number. A point's level is the largest over its
axes. The points of a level start once every coarser point has finished, all at the same
time, each warm-started from the nearest (Euclidean, each axis scaled to [0, 1]) *solved*
point of the coarser levels; so the warm starts, hence the rows, do not depend on the
executor or on timing.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy.spatial import cKDTree


def _bisection_levels(m: int) -> list[int]:
    """Level of each of ``m`` sorted values: middle 0, ends 1, then interval midpoints."""
    levels = [-1] * m
    mid = (m - 1) // 2
    levels[mid] = 0
    for end in (0, m - 1):
        if levels[end] < 0:
            levels[end] = 1
    intervals = [(0, mid), (mid, m - 1)]
    depth = 2
    while intervals:
        nxt = []
        for a, b in intervals:
            if b - a < 2:
                continue
            c = (a + b) // 2
            if levels[c] < 0:
                levels[c] = depth
            nxt += [(a, c), (c, b)]
        intervals, depth = nxt, depth + 1
    return levels


def scaled_coordinates(points: Sequence[dict[str, float]]) -> np.ndarray:
    """The points as an (n, d) array, each parameter scaled to [0, 1] over the sweep."""
    names = list(points[0]) if points else []
    coords = np.array([[p[k] for k in names] for p in points], float).reshape(len(points), len(names))
    lo, hi = coords.min(axis=0, initial=np.inf), coords.max(axis=0, initial=-np.inf)
    result: np.ndarray = (coords - lo) / np.where(hi > lo, hi - lo, 1.0)
    return result


def levels(points: Sequence[dict[str, float]], random_names: Sequence[str] = (), samples: int = 1) -> tuple[int, ...]:
    """The coarse-to-fine level of every point (see the module docstring).

    Args:
        points: The points, in :meth:`~biped_pin.studies.spec.SweepSpec.points` order (the
            random samples vary fastest).
        random_names: Names of the random parameters.
        samples: Number of random samples.
    """
    n = len(points)
    if n == 0:
        return ()
    names = list(points[0])
    coords = np.array([[p[k] for k in names] for p in points], float)
    level = np.zeros(n, int)
    for j, name in enumerate(names):
        if name in random_names:
            continue
        values = sorted(set(coords[:, j]))
        table = dict(zip(values, _bisection_levels(len(values)), strict=True))
        level = np.maximum(level, [table[v] for v in coords[:, j]])
    if random_names:
        sample = np.arange(n) % samples
        level = np.maximum(level, [math.ceil(math.log2(i + 1)) for i in sample])
    return tuple(int(v) for v in level)


class NearestSolved:
    """The nearest solved point of the coarser levels (scaled coordinates), for warm starts."""

    def __init__(self, scaled: np.ndarray, candidates: Sequence[int]) -> None:
        self._candidates = list(candidates)
        self._tree = cKDTree(scaled[self._candidates]) if self._candidates else None
        self._scaled = scaled

    def __call__(self, i: int) -> int | None:
        """Index of the solved point nearest to point ``i``, or None when there is none."""
        if self._tree is None:
            return None
        _, k = self._tree.query(self._scaled[i], k=1)
        return self._candidates[int(k)]


def settled_parents(
    scaled: np.ndarray,
    points: Sequence[int],
    solved: Sequence[int],
    pending: Sequence[int],
    margin: float = 1e-9,
) -> dict[int, int]:
    """The points of the next level whose warm-start parent is known before their level starts.

    Once every coarser point is done, a point's parent is the nearest *solved* coarser point
    (:class:`NearestSolved`); a coarser point still running (``pending``) can only add a
    candidate. So when the nearest of the ``solved`` ones is unique (nearer than the second
    by the relative ``margin``, which also covers rounding) and nearer than every pending
    point by the same margin, it is the parent whatever the pending points turn out to be,
    and the point may start now without changing any row.

    Args:
        scaled: :func:`scaled_coordinates` of all points.
        points: Candidates to start (indices of the next level).
        solved: Coarser points done with a solution.
        pending: Coarser points not done yet.
        margin: Relative distance margin.

    Returns:
        Point -> parent, for the candidates whose parent is settled.
    """
    if not len(points) or not len(solved):
        return {}
    k = min(2, len(solved))
    dist, idx = cKDTree(scaled[list(solved)]).query(scaled[list(points)], k=k)
    dist, idx = np.reshape(dist, (len(points), k)), np.reshape(idx, (len(points), k))
    ok = np.ones(len(points), bool) if k == 1 else dist[:, 0] < dist[:, 1] * (1.0 - margin)
    if len(pending):
        near_pending, _ = cKDTree(scaled[list(pending)]).query(scaled[list(points)], k=1)
        ok &= dist[:, 0] < np.reshape(near_pending, len(points)) * (1.0 - margin)
    return {int(p): int(solved[int(idx[n, 0])]) for n, p in enumerate(points) if ok[n]}
