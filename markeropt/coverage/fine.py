"""Honest coverage: a layout's coverage on a fine, independent random pose sample, with a confidence interval.

The optimisation counts the K poses of the scenario (a grid, paper §3), so its coverage carries the
discretisation error of that grid — and, for a layout optimised on it, an optimistic bias. Here the
layout is evaluated on N fresh poses drawn from the continuous pose model (docs/fine_coverage.md):

* position uniform over the free space (inside the boundary, outside obstacles, at least
  ``poses.clearance_m`` from every wall — the grid's own rule), heading uniform in [0, 2π);
* weight of a pose: the product of the ``[[interest]]`` weights of the regions holding it (as the grid);
* seeded, from a random stream separate from the one ``poses.random`` uses, so it never repeats the
  optimisation's poses;
* seen: by the marker model (docs/marker_model.md), the interval kernel on the fresh poses
  (:func:`markeropt.site.visibility.markers_seen`), each marker with its type's range and size.

The estimate is the weighted fraction p̂ = Σ w_i y_i / Σ w_i of poses seeing at least ``min_views``
markers. Its interval is Wilson's score interval — with n the sample size when all weights are equal,
otherwise with the effective size n_eff = p̂(1 − p̂)/v̂, v̂ the linearised (delta-method) variance of
the ratio estimator (Kish's (Σw)²/Σw² when p̂ is 0 or 1).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Iterable

import numpy as np

from markeropt.coverage.evaluate import evaluate_coverage
from markeropt.errors import MarkeroptError
from markeropt.site.markers import resolve_markers, resolve_types
from markeropt.site.poses import Poses, _random_poses, interest_weight
from markeropt.site.visibility import markers_seen
from markeropt.site.site import site_of

if TYPE_CHECKING:
    from markeropt.model.scenario import Scenario

__all__ = ["FineCoverage", "fine_coverage", "fine_poses", "wilson_interval"]

#: Second entropy word of the fine sample's seed: keeps it apart from ``poses.random``'s stream.
_FINE_STREAM = 0x66696E65

#: Pose × wall elements per chunk of the point test (bounds memory at 10^6 poses).
CHUNK_ELEMENTS = 2_000_000


@dataclass(frozen=True)
class FineCoverage:
    """Coverage of a layout on N random poses, with a ``confidence`` interval [low, high].

    ``grid_coverage`` is the same layout's coverage on the scenario's own poses; ``grid_coverage −
    coverage`` is the error the pose discretisation introduces (up to the sampling error).
    """

    coverage: float
    low: float
    high: float
    confidence: float
    n: int
    effective_n: float
    interval: str
    seed: int
    min_views: int
    grid_coverage: float
    grid_poses: int

    def to_dict(self) -> dict:
        return asdict(self)

    def __str__(self) -> str:
        return (f"fine coverage {100 * self.coverage:.3f} % ({100 * self.confidence:g} % CI {100 * self.low:.3f}–"
                f"{100 * self.high:.3f} %, {self.n} random poses, seed {self.seed}); grid {100 * self.grid_coverage:.3f} % "
                f"on {self.grid_poses} poses")


def wilson_interval(p: float, n: float, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson's score interval for a proportion p observed on n (possibly effective) trials."""
    from scipy.stats import norm

    z = float(norm.ppf(0.5 + confidence / 2.0))
    z2n = z * z / n
    centre = (p + z2n / 2.0) / (1.0 + z2n)
    half = z / (1.0 + z2n) * math.sqrt(max(p * (1.0 - p), 0.0) / n + z2n / (4.0 * n))
    return max(0.0, centre - half), min(1.0, centre + half)


def fine_poses(sc: "Scenario", n: int, seed: int = 0) -> Poses:
    """N poses of the continuous pose model (module docstring), weighted by the interest regions."""
    stream = int(np.random.SeedSequence((int(seed), _FINE_STREAM)).generate_state(1)[0])
    xy, yaw = _random_poses(sc, int(n), stream, sc.pose_settings.clearance_m, site_of(sc).walls)
    return Poses(xy, yaw, interest_weight(sc, xy), xy, np.arange(len(xy)))  # every random pose has its own position


def fine_coverage(sc: "Scenario", markers: Iterable, n: int = 100_000, *, seed: int = 0, min_views: int = 1,
                  confidence: float = 0.95) -> FineCoverage:
    """Coverage of ``markers`` on ``n`` fresh random poses with a Wilson ``confidence`` interval.

    ``markers`` as for :func:`~markeropt.coverage.evaluate.evaluate_coverage` (typed markers use their
    type's range). Memory is bounded by chunking the poses; cost O(n · markers · walls).
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise MarkeroptError(f"the number of fine poses must be a whole number ≥ 1, not {n!r}", key="n")
    if not 0 < confidence < 1:
        raise MarkeroptError(f"the confidence level must be in (0, 1), not {confidence!r}", key="confidence")
    markers = list(markers)
    face, offset = resolve_markers(sc, markers)
    kind = resolve_types(sc, markers)
    poses = fine_poses(sc, n, seed)
    step = max(1000, CHUNK_ELEMENTS // max(1, len(site_of(sc).walls)))
    sw = swy = sw2 = sw2y = 0.0
    for a in range(0, n, step):
        b = min(n, a + step)
        part = Poses(poses.xy[a:b], poses.yaw[a:b], poses.weight[a:b], poses.xy[a:b], np.arange(b - a))
        views = markers_seen(sc, face, offset, kind, poses=part).sum(axis=1)
        y = views >= min_views
        w = part.weight
        sw, swy, sw2, sw2y = sw + w.sum(), swy + w[y].sum(), sw2 + (w * w).sum(), sw2y + (w[y] ** 2).sum()
    p = swy / sw
    if np.ptp(poses.weight) == 0:
        n_eff, how = float(n), "wilson"
    else:
        # Σ w²(y − p)² = Σ_{y=1} w² (1 − p)² + Σ_{y=0} w² p², over (Σ w)², with the n/(n − 1) correction
        v = (sw2y * (1 - p) ** 2 + (sw2 - sw2y) * p**2) / sw**2 * n / max(n - 1, 1)
        n_eff = p * (1 - p) / v if v > 0 and 0 < p < 1 else sw**2 / sw2
        how = "wilson, effective n from the linearised variance of the weighted ratio"
    low, high = wilson_interval(p, n_eff, confidence)
    grid = evaluate_coverage(sc, markers, min_views=min_views)
    return FineCoverage(coverage=float(p), low=low, high=high, confidence=confidence, n=int(n), effective_n=float(n_eff),
                        interval=how, seed=int(seed), min_views=int(min_views), grid_coverage=float(grid),
                        grid_poses=len(site_of(sc).poses))
