"""The simulated camera: which markers in view a corner detector finds, the noise-free measurements of those in view, and noisy corner readings."""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from markeropt.localization.marker_set import MarkerSet
from markeropt.localization.models import marker_corners, marker_edges
from markeropt.localization.trajectory import GroundTruth

if TYPE_CHECKING:
    from markeropt.model.scenario import Scenario

__all__ = ["corner_detected", "noise_free_measurements", "corner_readings"]


def corner_detected(sc: "Scenario", ms: MarkerSet, truth: GroundTruth, vis: np.ndarray, min_side_px: float) -> np.ndarray:
    """(N, n) bool: the views of ``vis`` (the visibility rules') in which a corner detector finds the
    marker — both vertical edges in front of the camera and inside the image, and the image's
    shortest side (the two edges' heights f·s/z_C and their horizontal distance, a lower bound on
    the top and bottom sides) at least ``min_side_px``.

    Against the visibility kernel's range rule: frontally the side is f·s/d, so the detector alone
    would see a marker of side s = 0.15 m to d = f·s/min_side_px = 11.2 m (f = 895 px, 12 px) —
    beyond the ArUco range of 4.4 m the kernel keeps; obliquely the horizontal extent f·s·cos θ/d
    binds first: at 4.4 m a marker is found up to θ ≈ 67° from its normal, at 2 m to ≈ 80°.
    """
    meas = marker_corners(sc.camera.focal_px, sc.markers.size_m)
    out = np.zeros_like(vis, dtype=bool)
    k_idx, m_idx = np.nonzero(vis)
    if not len(k_idx):
        return out
    edges = marker_edges(ms.xy, ms.normal, meas.size_m)
    z = np.asarray(meas.h.map(len(k_idx))(truth.s[k_idx].T, edges[m_idx].T)).T  # (K, 4)
    half = sc.camera.image_width_px / 2.0
    with np.errstate(invalid="ignore"):
        ok = (z[:, 2] > 0) & (z[:, 3] > 0) & (np.abs(z[:, 0]) <= half) & (np.abs(z[:, 1]) <= half)
        ok &= np.minimum(np.minimum(z[:, 2], z[:, 3]), z[:, 1] - z[:, 0]) >= min_side_px
    out[k_idx[ok], m_idx[ok]] = True
    return out


def noise_free_measurements(meas, truth: GroundTruth, params: np.ndarray, vis: np.ndarray):
    """The noise-free measurements of every (step, marker) in view, with one vectorised CasADi call:
    (h, the marker of each, ptr) with step k's in ``h[ptr[k]:ptr[k + 1]]`` — (K,) for the one-pixel
    models, (K, dim_z) otherwise; ``params`` (n, dim_m) the markers' parameters."""
    k_idx, m_idx = np.nonzero(vis)
    if len(k_idx):
        h = np.asarray(meas.h.map(len(k_idx))(truth.s[k_idx].T, params[m_idx].T))
        h = h.reshape(-1) if meas.dim_z == 1 else h.T.copy()
    else:
        h = np.empty(0) if meas.dim_z == 1 else np.empty((0, meas.dim_z))
    return h, m_idx, np.searchsorted(k_idx, np.arange(len(truth) + 1))


def corner_readings(h: np.ndarray, sigma: float, rng: np.random.Generator) -> np.ndarray:
    """(n, 4) noisy [u_l, u_r, h_l, h_r] from noise-free ones (n, 4): each marker's 4 corners' 8 image
    coordinates get σ px of noise (in the order u_l top, u_l bottom, u_r top, u_r bottom, then the
    same four v); an edge's u is the mean of its corners' u, its height the difference of their v."""
    e = sigma * rng.standard_normal((len(h), 8))
    z = h.copy()
    z[:, 0] += 0.5 * (e[:, 0] + e[:, 1])
    z[:, 1] += 0.5 * (e[:, 2] + e[:, 3])
    z[:, 2] += e[:, 5] - e[:, 4]
    z[:, 3] += e[:, 7] - e[:, 6]
    return z
