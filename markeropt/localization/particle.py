"""The marginalised particle filter: a Bayesian filter that keeps the posterior's shape.

Both process models are affine in the velocities l = (vx, vy, ω) given the pose ξ = (x, y, ψ) —
the constant-velocity model is linear, the IMU model rotates its input by the pose's own ψ — and a
marker's pixel depends on the pose only (eq. 25). So the posterior factors as

    p(ξ_{0:k}, l_k | z_{0:k}) = p(l_k | ξ_{0:k}) · p(ξ_{0:k} | z_{0:k}),

the first factor Gaussian: a Kalman filter per pose history (Schön, Gustafsson & Nordlund 2005).
Particles carry the pose, each with the mean and covariance of its velocities; only the three pose
dimensions are sampled, which is what makes a 1 px bearing against a decimetre-wide belief
affordable. Per step:

1. **predict** — every particle's (ξ, l) goes through the process model, exactly: the joint
   predictive of (ξ', l') given the particle is Gaussian, mean f(s, u), covariance
   F_l P_l F_lᵀ + G U Gᵀ + Q (F_l the columns of ∂f/∂s for l) — the EKF's prediction (eqs. 18–19)
   of each particle, whose pose is known, mapped over them in one CasADi call;
2. **look ahead** (auxiliary particle filter, Pitt & Shephard 1999) — when the particles'
   predictive likelihoods of the step's pixels (linearised, the pose covariance × 1.5) are uneven
   (effective sample size below half), the particles are resampled by them first, so that the ones
   the pixels will keep are the ones propagated; not otherwise, as resampling costs diversity;
3. **propose** — each particle's new pose is drawn from its predictive pose Gaussian updated by the
   pixels' implicit equations f·x_C − z·z_C = 0 (``models.marker_pixel_implicit``, linear in the
   position given the yaw: the linearised optimal proposal, linearised where z − h(s) is not), mixed with 10 % of
   the predictive itself (defensive, Hesterberg 1995), and weighted by the exact pixel likelihood ×
   predictive / (proposal × look-ahead);
4. **condition** — the velocities given the drawn pose, from the joint predictive (Gaussian
   conditioning: this is where the pose's motion tells the velocities);
5. systematic resampling when the effective sample size drops below half.

The estimate ``x``, ``P`` is the mixture's mean and covariance, so NEES and NIS are computed as
for the EKF; the NIS is that of the pixels' predictive mean and covariance (one predictive draw
per particle). As the number of particles grows the filter tends to the exact posterior given the
pixels (like the EKF, it leaves out which markers were detected and which not): the reference the
Gaussian filters are measured against in docs/localization.md (Consistency) — only in the limit:
with the IMU model the yaw is a random walk of small steps, whose spread the particles regain
slowly once resampling has thinned them. It has the EKF's names
(``x``, ``P``, ``Q``, ``R``, ``U``, ``predict``, ``update``, ``nis``) and takes its place in
:func:`~markeropt.localization.simulate.fly` (``FilterSettings(particles=N)``).

References: T. Schön, F. Gustafsson, P.-J. Nordlund, "Marginalized particle filters for mixed
linear/nonlinear state-space models", IEEE Trans. Signal Processing 53(7), 2005; M. K. Pitt,
N. Shephard, "Filtering via simulation: auxiliary particle filters", JASA 94(446), 1999;
A. Doucet, S. Godsill, C. Andrieu, "On sequential Monte Carlo sampling methods for Bayesian
filtering", Statistics and Computing 10, 2000 (the linearised optimal proposal).
"""
from __future__ import annotations

import numpy as np

from markeropt.localization.ekf_functions import Buffered, predict_function
from markeropt.localization.models import DIM_X, ProcessModel, wrap_angle

__all__ = ["MarginalizedParticleFilter", "pixel_geometry"]

#: the state's pose components (x, y, ψ), which the pixels see, and the velocities (vx, vy, ω)
POSE, LIN = np.array([0, 1, 4]), np.array([2, 3, 5])
LOOKAHEAD_INFLATION = 1.5  # the look-ahead's pose covariance factor: wider than the proposal's need
DEFENSIVE = 0.1
_JITTER = 1e-12


def pixel_geometry(pose: np.ndarray, X: np.ndarray, f: float):
    """The pixels of markers ``X`` (n, 2) from poses ``pose`` (N, 3), and what the filter needs of them.

    Returns (h, z_C, x_C, Dx, Dz): the pixels f·x_C/z_C (N, n) of eq. 25, depth and lateral offset in
    the camera frame (N, n), and their derivatives in the pose, (N, n, 3) each — the camera frame of
    ``models._camera_frame`` in numpy, over many poses at once.
    """
    dx, dy = X[None, :, 0] - pose[:, None, 0], X[None, :, 1] - pose[:, None, 1]
    c, s = np.cos(pose[:, 2])[:, None], np.sin(pose[:, 2])[:, None]
    z_c, x_c = c * dx + s * dy, s * dx - c * dy
    Dx = np.stack(np.broadcast_arrays(-s, c, z_c), axis=-1)  # ∂x_C/∂(x, y, ψ)
    Dz = np.stack(np.broadcast_arrays(-c, -s, -x_c), axis=-1)  # ∂z_C/∂(x, y, ψ)
    with np.errstate(divide="ignore", invalid="ignore"):
        h = f * x_c / z_c
    return h, z_c, x_c, Dx, Dz


def _log_normal(x: np.ndarray, m: np.ndarray, L: np.ndarray) -> np.ndarray:
    """log N(x; m, L Lᵀ) up to the constant, batched over the leading axis."""
    u = np.linalg.solve(L, (x - m)[..., None])[..., 0]
    return -0.5 * (u**2).sum(-1) - np.log(np.diagonal(L, axis1=-2, axis2=-1)).sum(-1)


def _cholesky(C: np.ndarray) -> np.ndarray:
    return np.linalg.cholesky(0.5 * (C + np.swapaxes(C, -1, -2)) + _JITTER * np.eye(C.shape[-1]))


def _systematic(w: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    n = len(w)
    return np.minimum(np.searchsorted(np.cumsum(w), (rng.random() + np.arange(n)) / n), n - 1)


class MarginalizedParticleFilter:
    """Rao–Blackwellised particle filter over s = [x, y, vx, vy, ψ, ω]: pose particles, each with a
    Kalman filter over its velocities (module docstring).

    Parameters
    ----------
    process : ProcessModel — ``constant_velocity`` or ``imu_driven`` (affine in vx, vy, ω given the pose).
    focal_px : the camera's f (``marker_pixel``'s): the filter uses the pixel's exact likelihood.
    x, P : the Gaussian prior.  Q : (6, 6) process noise.  R : a pixel's noise variance, px².
    U : the IMU input's covariance (IMU model).  particles : how many.  rng : numpy Generator.
    jit : compile the particles' prediction to machine code (needs a C compiler; `research/particle_vs_kalman.py` times it).

    Attributes
    ----------
    x, P : the mixture's mean and covariance (after ``predict``: of the predictive).
    y, S, nis : the last update's innovation against the pixels' predictive mean, its covariance and
        yᵀS⁻¹y.  ess : the effective sample size after the last update.
    """

    def __init__(self, process: ProcessModel, focal_px: float, x, P, Q, R: float = 1.0, U=None, *,
                 particles: int = 20_000, rng: np.random.Generator | None = None, jit: bool = False):
        self.process, self.f, self.particles = process, float(focal_px), int(particles)
        self.Q, self.R = np.asarray(Q, float), float(R)
        self.U = np.zeros((process.n_u, process.n_u)) if U is None else np.asarray(U, float)
        # the EKF's prediction, mapped over the particles: exact for each, whose pose is known (P's pose
        # block 0) and whose model is affine in the velocities; u, Q, U shared by all
        fn = predict_function(process, bool(jit)).map("predict_particles", "serial", self.particles, [2, 3, 4], [])
        self._step = Buffered(fn)
        self.reset(x, P, rng)

    # ------------------------------------------------------------------------------ the state
    def reset(self, x, P, rng: np.random.Generator | None = None) -> None:
        """Start again from the Gaussian prior N(``x``, ``P``) (and a new random stream, if given)."""
        if rng is not None or not hasattr(self, "rng"):
            self.rng = np.random.default_rng() if rng is None else rng
        n = self.particles
        # the prior is a predictive not yet drawn from: every particle holds N(x, P)
        self._pred = (np.repeat(np.asarray(x, float).reshape(1, DIM_X), n, axis=0),
                      np.repeat(np.asarray(P, float).reshape(1, DIM_X, DIM_X), n, axis=0))
        self._pose = self._lin = self._linP = None
        self._logw = np.zeros(n)
        self._cache = None
        self.y = self.S = None
        self.nis, self.ess = float("nan"), float(n)

    def _weights(self) -> np.ndarray:
        w = np.exp(self._logw - self._logw.max())
        return w / w.sum()

    def _moments(self):
        w = self._weights()
        if self._pred is not None:
            pts, covs = self._pred
        else:
            pts = np.empty((self.particles, DIM_X))
            pts[:, POSE], pts[:, LIN] = self._pose, self._lin
            covs = None
        ref = pts[0, 4]
        d4 = wrap_angle(pts[:, 4] - ref)  # ψ relative to one particle's: the cloud spans far less than π
        mean = w @ pts
        mean[4] = ref + w @ d4
        D = pts - mean
        D[:, 4] = d4 - (mean[4] - ref)
        cov = (D * w[:, None]).T @ D
        if covs is None:
            cov[np.ix_(LIN, LIN)] += np.einsum("n,nab->ab", w, self._linP)
        else:
            cov += np.einsum("n,nab->ab", w, covs)
        return mean, 0.5 * (cov + cov.T)

    def _cached(self):
        if self._cache is None:  # x and P are read together: the mixture's moments once per state
            self._cache = self._moments()
        return self._cache

    x = property(lambda self: self._cached()[0].copy(), doc="(6,) the mixture's mean.")
    P = property(lambda self: self._cached()[1].copy(), doc="(6, 6) the mixture's covariance.")

    # ------------------------------------------------------------------------------ predict
    def predict(self, u=None) -> None:
        """Every particle's joint Gaussian predictive of (ξ', l') (eqs. 18–19 per particle, exact given
        its pose); the poses are drawn at the next ``update`` (or here, when two predictions follow)."""
        if self._pred is not None:
            self._draw()
        n, b = self.particles, self._step
        s = b.args[0].reshape(n, DIM_X)  # CasADi's column-major (6, n) is numpy's row-major (n, 6)
        s[:, POSE], s[:, LIN] = self._pose, self._lin
        cov = b.args[1].reshape(n, DIM_X, DIM_X)  # block i of the (6, 6n) input: Σᵢ transposed, Σᵢ symmetric
        cov[:] = 0.0
        cov[:, LIN[:, None], LIN[None, :]] = self._linP
        if u is not None:
            b.args[2][:] = np.asarray(u, float).reshape(-1)
        b.args[3][:] = self.Q.T.reshape(-1)
        b.args[4][:] = self.U.T.reshape(-1)
        b.run()
        mean, cov = b.res[0].reshape(n, DIM_X).copy(), b.res[1].reshape(n, DIM_X, DIM_X).copy()
        self._pred, self._cache = (mean, 0.5 * (cov + cov.transpose(0, 2, 1))), None

    # ------------------------------------------------------------------------------- update
    def update(self, z, markers, R: float | None = None) -> None:
        """Fuse the pixels ``z`` (n,) of the markers at ``markers`` (n, 2) (module docstring, steps 2–5)."""
        R = self.R if R is None else float(R)
        z, X = np.asarray(z, float).reshape(-1), np.asarray(markers, float).reshape(-1, 2)
        if len(z) == 0:
            return
        if self._pred is None:  # a second update at the same step: the poses are drawn, only reweight
            h, z_c = pixel_geometry(self._pose, X, self.f)[:2]
            self._logw = self._logw + self._log_likelihood(z, h, z_c, R)
            self._finish()
            return
        mean, cov = self._pred
        m, C = mean[:, POSE], cov[:, POSE[:, None], POSE[None, :]]
        Lc = _cholesky(C)
        self._innovation(z, X, R, m, Lc)
        if self._pose is not None:  # 2. look ahead (not at the prior: its particles are all alike)
            h, z_c, x_c, Dx, Dz = pixel_geometry(m, X, self.f)
            ahead = (z_c > 0).all(axis=1)  # elsewhere the particle cannot explain the pixels: λ = 0
            with np.errstate(divide="ignore", invalid="ignore"):
                Hz = self.f * (Dx * z_c[..., None] - x_c[..., None] * Dz) / (z_c**2)[..., None]  # ∂h/∂pose
            Hz = np.where(ahead[:, None, None], Hz, 0.0)
            Sl = Hz @ (LOOKAHEAD_INFLATION * C) @ Hz.transpose(0, 2, 1) + R * np.eye(len(z))
            r = np.where(ahead[:, None], z[None] - h, 0.0)
            lam = (-0.5 * np.einsum("ni,ni->n", r, np.linalg.solve(Sl, r[..., None])[..., 0])
                   - 0.5 * np.linalg.slogdet(Sl)[1])
            lam = np.where(ahead, lam, -1e300)
            lw = self._logw + lam
            w1 = np.exp(lw - lw.max())
            w1 /= w1.sum()
            if 1.0 / (w1**2).sum() < self.particles / 2:  # only when needed: resampling costs diversity
                idx = _systematic(w1, self.rng)
                mean, cov, m, C, Lc = mean[idx], cov[idx], m[idx], C[idx], Lc[idx]
                self._pred = (mean, cov)
                self._logw = -lam[idx]
        # 3. propose from the implicit update of each particle's predictive pose
        h, z_c, x_c, Dx, Dz = pixel_geometry(m, X, self.f)
        ahead = (z_c > 0).all(axis=1)  # elsewhere the proposal is the predictive itself
        Hc = np.where(ahead[:, None, None], self.f * Dx - z[None, :, None] * Dz, 0.0)  # ∂c/∂pose, c = f·x_C − z·z_C
        zc2 = np.where(ahead[:, None], z_c**2, 1.0)
        Sc = Hc @ C @ Hc.transpose(0, 2, 1) + R * zc2[..., None] * np.eye(len(z))
        K = np.linalg.solve(Sc, Hc @ C).transpose(0, 2, 1)
        mq = m - np.einsum("naj,nj->na", K, np.where(ahead[:, None], self.f * x_c - z[None] * z_c, 0.0))
        Lq = _cholesky(C - K @ Sc @ K.transpose(0, 2, 1))
        eps = self.rng.standard_normal((self.particles, 3))
        prior = (self.rng.random(self.particles) < DEFENSIVE)[:, None]
        new = np.where(prior, m + np.einsum("nab,nb->na", Lc, eps), mq + np.einsum("nab,nb->na", Lq, eps))
        lp = _log_normal(new, m, Lc)
        lq = np.logaddexp(np.log(DEFENSIVE) + lp, np.log1p(-DEFENSIVE) + _log_normal(new, mq, Lq))
        h, z_c = pixel_geometry(new, X, self.f)[:2]
        self._logw = self._logw + self._log_likelihood(z, h, z_c, R) + lp - lq
        self._condition(new)
        self._finish()

    def _log_likelihood(self, z, h, z_c, R):
        """log N(z; h, R) per particle, −∞ where a marker is behind the camera (exact pixel likelihood)."""
        with np.errstate(invalid="ignore"):
            ll = -0.5 * ((z[None] - h) ** 2).sum(axis=1) / R
        return np.where((z_c > 0).all(axis=1), ll, -np.inf)

    def _innovation(self, z, X, R, m, Lc) -> None:
        """y, S, NIS against the pixels' predictive: one draw per particle from its predictive pose."""
        w = self._weights()
        d = m + np.einsum("nab,nb->na", Lc, self.rng.standard_normal((self.particles, 3)))
        h, z_c = pixel_geometry(d, X, self.f)[:2]
        ok = (z_c > 0).all(axis=1)
        if not (w * ok).any():  # no predicted pose has the markers ahead: no predictive to test against
            self.y, self.S, self.nis = None, None, float("nan")
            return
        w = np.where(ok, w, 0.0)
        w = w / w.sum()
        h = np.where(ok[:, None], h, 0.0)
        zh = w @ h
        D = h - zh
        self.S = (D * w[:, None]).T @ D + R * np.eye(len(z))
        self.y = z - zh
        self.nis = float(self.y @ np.linalg.solve(self.S, self.y))

    def _draw(self) -> None:
        """Draw the poses of a pending predictive without a measurement (weights unchanged)."""
        mean, cov = self._pred
        m, C = mean[:, POSE], cov[:, POSE[:, None], POSE[None, :]]
        self._condition(m + np.einsum("nab,nb->na", _cholesky(C), self.rng.standard_normal((self.particles, 3))))

    def _condition(self, pose: np.ndarray) -> None:
        """4. The velocities given the drawn pose: Gaussian conditioning of each joint predictive."""
        mean, cov = self._pred
        C = cov[:, POSE[:, None], POSE[None, :]] + _JITTER * np.eye(3)
        Clp = cov[:, LIN[:, None], POSE[None, :]]
        Kl = np.linalg.solve(C, Clp.transpose(0, 2, 1)).transpose(0, 2, 1)  # C symmetric
        self._lin = mean[:, LIN] + np.einsum("nab,nb->na", Kl, pose - mean[:, POSE])
        Pl = cov[:, LIN[:, None], LIN[None, :]] - Kl @ Clp.transpose(0, 2, 1)
        self._linP = 0.5 * (Pl + Pl.transpose(0, 2, 1))
        self._pose, self._pred, self._cache = pose, None, None

    def _finish(self) -> None:
        """5. Effective sample size; systematic resampling below half. When no particle explains the
        pixels (a marker behind every particle's camera: the filter has lost track) the weights stay
        equal, as if the step had not been seen."""
        self._cache = None
        if not np.isfinite(self._logw).any():
            self._logw = np.zeros(self.particles)
        w = self._weights()
        self.ess = float(1.0 / (w**2).sum())
        if self.ess < self.particles / 2:
            idx = _systematic(w, self.rng)
            self._pose, self._lin, self._linP = self._pose[idx], self._lin[idx], self._linP[idx]
            self._logw = np.zeros(self.particles)
        else:
            with np.errstate(divide="ignore"):
                self._logw = np.log(w)
