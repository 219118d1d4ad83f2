"""Prototypes of more exact Gaussian updates than the second-order implicit one, on the study's flights.

    python -m research.update_prototypes [--runs 50] [--method M ...] [--flights ROOM:J ...]

docs/localization.md (Consistency) asks whether what is left of the filter's inconsistency on the
study's flights — the fixed-yaw ones above all — is the update's algebra or the Gaussian posterior
itself. Each method below replaces the update of ``FilterSettings(imu=True, measurement="implicit",
second_order=True)`` (the prediction is the library's, the flights, seeds and layouts those of
``research/consistency.py``) and prints, per flight, the share of in-view steps with the
run-averaged NEES inside / above its 95 % band, the NIS inside, and the RMS normalised error
eᵢ/√Pᵢᵢ of each state component:

* ``so`` — the library's update itself (the reference; equals the ``imu, implicit, 2nd`` row);
* ``seq`` — the same, one marker at a time (the farthest first): each later marker's second-order
  terms at the posterior of the earlier ones;
* ``is`` — importance-sampled moment matching: 5·10⁴ draws from the ``so`` posterior with its
  covariance doubled, weighted by prior × the exact pixel likelihood (markers ahead of the camera);
* ``gh`` — Gauss–Hermite quadrature over the yaw (9 nodes on the ``so`` posterior's yaw, σ × 1.5):
  given the yaw the implicit equation is linear in the position, so each node's update is an exact
  Kalman update of the prior conditioned on that yaw; the nodes' posteriors are moment-merged;
* ``split3``, ``split5`` — the prior split along its main axis into 3 or 5 Gaussians (Huber's
  univariate splitting library), each updated, merged back after the update;
* ``gsf`` — a persistent Gaussian-sum filter: before an update every component whose second-order
  term exceeds 10× the noise (tr T / tr R a², ``--gsf-ratio``) is split in 3 along the main
  direction of its whitened Hessian, twice at most (``--gsf-depth``); components are updated,
  reweighted by their innovation likelihood, and reduced to 8 (``--gsf-max``) by merging the closest
  pair (weighted Mahalanobis distance); the estimate and P are the mixture's moments. About 7× the
  cost of ``so`` and pure Python: minutes per flight;
* ``vgsf`` — the same idea vectorised over the components (numpy, batched second-order implicit
  updates, so hundreds of components are affordable): components whose tr T / tr R a² exceeds
  ``--vgsf-ratio`` are split in 3 along their whitened Hessian's main direction, up to
  ``--vgsf-depth`` times per update; each component is weighted by its pseudo-measurement's
  likelihood times Π|z_C| (the Jacobian from c back to the pixel, so components at different
  depths compare); components below 1e-9 of the largest weight are dropped and beyond
  ``--vgsf-max`` the lightest are moment-merged into one. With one component it is exactly ``so``;
* ``mpf`` — the library's marginalised particle filter (``FilterSettings(particles=N)``,
  ``--particles``, 20 000 by default; ``localization.particle``): pose particles, a Kalman filter over
  the velocities each, the exact pixel likelihood — the reference of a belief that is not Gaussian,
  converging on the exact posterior as N grows.

``--scale K`` multiplies every uncertainty's σ by K (``FilterSettings.scaled``).

The NIS of the merged methods is that of the mixture's predicted pseudo-measurement (``gsf``) or
the ``so`` update's (``is``, ``gh``, ``split*``, ``seq``); ``vgsf`` reports none (NaN), ``mpf`` that of
its predictive pixel moments.
"""
from __future__ import annotations

import argparse
import math
from dataclasses import replace
from pathlib import Path

import numpy as np

import markeropt as mo
from markeropt.io.layout_file import read_layout
from markeropt.localization import FilterSettings, sample_trajectory
from markeropt.localization.ekf_functions import measurement_hessian, noise_gain
from markeropt.localization.imu import preintegrate, read_imu
from markeropt.localization.models import wrap_angle
from markeropt.localization.simulate import fly as sim_fly
from markeropt.localization.simulate import make_filter, marker_set, visible_markers
from markeropt.localization.study import consistency_bands

ROOT = Path(__file__).resolve().parents[1]
SETTINGS = FilterSettings(imu=True, measurement="implicit", second_order=True)
SPLIT = {  # Huber et al.'s univariate splitting library: weights, means and σ of the parts, in σ units
    3: (np.array([0.2252246249, 0.5495507502, 0.2252246249]), np.array([-1.0575154615, 0.0, 1.0575154615]), 0.6715662887),
    5: (np.array([0.0763216491, 0.2474417860, 0.3524731300, 0.2474417860, 0.0763216491]),
        np.array([-1.6899729111, -0.8009283834, 0.0, 0.8009283834, 1.6899729111]), 0.4422555386),
}
GSF = {"ratio": 10.0, "depth": 2, "max": 8}  # --gsf-ratio, --gsf-depth, --gsf-max
VGSF = {"ratio": 1.0, "depth": 6, "max": 256}  # --vgsf-ratio, --vgsf-depth, --vgsf-max


class Updates:
    """The library's filter as a function (x, P, z, X) -> posterior, with the methods built on it."""

    def __init__(self, sc, settings: FilterSettings = SETTINGS, seed=123):
        self.st = settings
        self.ekf = make_filter(sc, settings)
        _, self.meas = settings.models(sc)
        self.f, self.R = sc.camera.focal_px, settings.R_px2
        self.rng = np.random.default_rng(seed)
        self.gh = np.polynomial.hermite_e.hermegauss(9)

    def so(self, x, P, z, X):
        """(x⁺, P⁺, log-likelihood of the pseudo-measurement, y, S) of the library's update."""
        ekf = self.ekf
        ekf.reset(x, P)
        ekf.update(z, X)
        y, S = ekf.y, ekf.S
        ll = -0.5 * y @ np.linalg.solve(S, y) - 0.5 * np.linalg.slogdet(S)[1]
        return ekf.x.copy(), ekf.P.copy(), ll, y, S

    def predict(self, x, P, u, U):
        self.ekf.reset(x, P)
        self.ekf.U = U
        self.ekf.predict(u)
        return self.ekf.x.copy(), self.ekf.P.copy()

    def importance(self, x, P, z, X, draws=50_000):
        m, C, *_ = self.so(x, P, z, X)
        L, Lp = np.linalg.cholesky(4.0 * C), np.linalg.cholesky(P)
        eps = self.rng.standard_normal((draws, 6))
        S = m + eps @ L.T
        u = np.linalg.solve(Lp, (S - x).T).T
        log_w = -0.5 * (u**2).sum(1) + 0.5 * (eps**2).sum(1) + np.log(np.diag(L)).sum() - np.log(np.diag(Lp)).sum()
        dx, dy = X[:, 0][None] - S[:, :1], X[:, 1][None] - S[:, 1:2]
        c, s = np.cos(S[:, 4:5]), np.sin(S[:, 4:5])
        z_c, x_c = c * dx + s * dy, s * dx - c * dy
        with np.errstate(divide="ignore", invalid="ignore"):
            log_w = log_w - 0.5 * ((z[None] - self.f * x_c / z_c) ** 2).sum(1) / self.R
        log_w = np.where((z_c > 0).all(1), log_w, -np.inf)
        return _moments(np.exp(log_w - log_w.max()), S)

    def hermite(self, x, P, z, X):
        m, C, *_ = self.so(x, P, z, X)
        mq, sq = m[4], 1.5 * math.sqrt(C[4, 4])
        g = P[:, 4] / P[4, 4]  # the prior's regression on the yaw
        Pc = P - np.outer(g, P[4])  # conditioned on the yaw: its row and column are 0
        means, covs, log_w = [], [], []
        for t, w in zip(*self.gh):
            psi = mq + sq * t
            xi = x + g * (psi - x[4])
            mi, Ci, ll, *_ = self.so(xi, Pc, z, X)  # the yaw known: its second-order terms vanish
            means.append(mi), covs.append(Ci)
            log_w.append(math.log(w) - 0.5 * (psi - x[4]) ** 2 / P[4, 4] + 0.5 * t * t + ll)
        return _merge(np.array(log_w), means, covs)

    def split(self, x, P, z, X, parts):
        w, mu, sig = SPLIT[parts]
        lam, V = np.linalg.eigh(P)
        d = math.sqrt(lam[-1]) * V[:, -1]
        Pi = P - (1 - sig**2) * np.outer(d, d)
        res = [self.so(x + mi * d, Pi, z, X) for mi in mu]
        return _merge(np.log(w) + np.array([r[2] for r in res]), [r[0] for r in res], [r[1] for r in res])

    def nonlinearity(self, x, P, z, X):
        """tr T / tr (R a²) of the second-order update, and the whitened Hessian summed over markers."""
        Hs = [np.array(measurement_hessian(self.meas)(x, m, zi)) for m, zi in zip(X, z)]
        a2 = sum(float(noise_gain(self.meas)(x, m, zi)[0]) ** 2 for m, zi in zip(X, z))
        T = sum(0.5 * np.trace(A @ P @ A @ P) for A in Hs)
        L = np.linalg.cholesky(P + 1e-15 * np.eye(6))
        return T / (self.R * a2), L, sum(L.T @ A @ L for A in Hs)

    def gsf_split(self, comps, z, X, depth=None):
        depth = GSF["depth"] if depth is None else depth
        out = []
        w3, mu3, sig3 = SPLIT[3]
        for w, x, P in comps:
            ratio, L, A = self.nonlinearity(x, P, z, X)
            if depth == 0 or ratio < GSF["ratio"]:
                out.append((w, x, P))
                continue
            ev, V = np.linalg.eigh(A)
            d = L @ V[:, np.argmax(np.abs(ev))]
            Pn = P - (1 - sig3**2) * np.outer(d, d)
            out += self.gsf_split([(w * wi, x + mi * d, Pn) for wi, mi in zip(w3, mu3)], z, X, depth - 1)
        return out


def _moments(w, pts):
    w = w / w.sum()
    m = w @ pts
    D = pts - m
    return m, (D * w[:, None]).T @ D


def _merge(log_w, means, covs):
    w = np.exp(log_w - log_w.max())
    w /= w.sum()
    M = np.array(means)
    m = w @ M
    D = M - m
    return m, np.einsum("k,kij->ij", w, np.array(covs)) + np.einsum("k,ki,kj->ij", w, D, D)


def _reduce(comps):
    top = max(c[0] for c in comps)
    comps = [c for c in comps if c[0] > 1e-6 * top]
    while len(comps) > GSF["max"]:
        best = None
        for i in range(len(comps)):
            for j in range(i + 1, len(comps)):
                (wi, xi, Pi), (wj, xj, Pj) = comps[i], comps[j]
                d = xi - xj
                cost = wi * wj / (wi + wj) * d @ np.linalg.solve(Pi + Pj, d)
                if best is None or cost < best[0]:
                    best = (cost, i, j)
        _, i, j = best
        m, C = _merge(np.log([comps[i][0], comps[j][0]]), [comps[i][1], comps[j][1]], [comps[i][2], comps[j][2]])
        comps = [c for k, c in enumerate(comps) if k not in (i, j)] + [(comps[i][0] + comps[j][0], m, C)]
    return comps


def _flight_inputs(ms, g, rng, vis, up: Updates):
    """What ``simulate.fly`` draws, in its order: the initial estimate x0, the noise-free pixels h of
    every (step, marker) in view with the step pointers ptr and marker indices, the preintegrated
    IMU inputs us and their covariances Us."""
    st = up.st
    x0 = g.s[0] + np.linalg.cholesky(st.P0) @ rng.standard_normal(6)
    k_idx, m_idx = np.nonzero(vis)
    h = np.asarray(up.meas.h.map(len(k_idx))(g.s[k_idx].T, ms.xy[m_idx].T)).reshape(-1) if len(k_idx) else np.empty(0)
    ptr = np.searchsorted(k_idx, np.arange(len(g) + 1))
    nd, gd = st.acc_noise_density, math.radians(st.gyro_noise_density_deg)
    us, Us = preintegrate(*read_imu(g.acc, g.gyro, st.dt, nd, gd, rng), st.dt, nd, gd)
    return x0, h, ptr, m_idx, us, Us


def fly(sc, ms, g, rng, vis, up: Updates, method: str):
    """One flight, the settings' noise draws in fly()'s order; returns NEES, NIS, n_seen, eᵢ/√Pᵢᵢ per step."""
    st, N, P0 = up.st, len(g), up.st.P0
    x0, h, ptr, m_idx, us, Us = _flight_inputs(ms, g, rng, vis, up)
    comps = [(1.0, x0, P0.copy())]
    xs, Ps, nis = np.empty((N, 6)), np.empty((N, 6, 6)), np.full(N, np.nan)
    for k in range(N):
        if k:
            comps = [(w, *up.predict(x, P, us[k - 1], Us[k - 1])) for w, x, P in comps]
        a, b = ptr[k], ptr[k + 1]
        z = h[a:b] + math.sqrt(st.R_px2) * rng.standard_normal(b - a)
        if b > a:
            X = ms.xy[m_idx[a:b]]
            if method == "gsf":
                res = [(w, *up.so(x, P, z, X)) for w, x, P in up.gsf_split(comps, z, X)]
                log_w = np.log([r[0] for r in res]) + np.array([r[3] for r in res])
                w = np.exp(log_w - log_w.max())
                w /= w.sum()
                y = sum(wi * r[4] for wi, r in zip(w, res))
                S = sum(wi * (r[5] + np.outer(r[4] - y, r[4] - y)) for wi, r in zip(w, res))
                nis[k] = y @ np.linalg.solve(S, y)
                comps = _reduce([(wi, r[1], r[2]) for wi, r in zip(w, res)])
            else:
                (x, P), = [(c[1], c[2]) for c in comps]
                _, _, _, y, S = up.so(x, P, z, X)
                nis[k] = y @ np.linalg.solve(S, y)
                if method == "so":
                    x, P = up.so(x, P, z, X)[:2]
                elif method == "seq":
                    for i in np.argsort(-np.hypot(*(X - x[:2]).T)):  # one marker at a time, the farthest first
                        x, P = up.so(x, P, z[i:i + 1], X[i:i + 1])[:2]
                elif method == "is":
                    x, P = up.importance(x, P, z, X)
                elif method == "gh":
                    x, P = up.hermite(x, P, z, X)
                else:
                    x, P = up.split(x, P, z, X, int(method[5:]))
                comps = [(1.0, x, P)]
        xs[k], Ps[k] = _merge(np.log([c[0] for c in comps]), [c[1] for c in comps], [c[2] for c in comps])
    e = xs - g.s
    e[:, 4] = wrap_angle(e[:, 4])
    nees = np.einsum("ki,ki->k", e, np.linalg.solve(Ps, e[..., None])[..., 0])
    return nees, nis, np.diff(ptr), e / np.sqrt(np.einsum("kii->ki", Ps))


def _gsf_terms(mu, Q, z, X, f, R):
    """Batched second-order implicit update of N Gaussians N(mu_i, Q_i) with the n pixels z of markers
    X: posterior means, covariances, log-likelihoods of z (with the Jacobian Π|z_C|), the
    nonlinearity tr T / tr R a² and the Hessian Σ_j ∂²c_j/∂s² of every component."""
    N, n = len(mu), len(z)
    dx, dy = X[None, :, 0] - mu[:, None, 0], X[None, :, 1] - mu[:, None, 1]  # (N, n)
    c, s = np.cos(mu[:, 4])[:, None], np.sin(mu[:, 4])[:, None]
    z_c, x_c = c * dx + s * dy, s * dx - c * dy
    Dx, Dz = np.zeros((N, n, 6)), np.zeros((N, n, 6))
    Dx[..., 0], Dx[..., 1], Dx[..., 4] = -s, c, z_c
    Dz[..., 0], Dz[..., 1], Dz[..., 4] = -c, -s, -x_c
    H = f * Dx - z[None, :, None] * Dz
    Hs = np.zeros((N, n, 6, 6))
    Hs[..., 0, 4] = Hs[..., 4, 0] = -f * c - z[None] * s
    Hs[..., 1, 4] = Hs[..., 4, 1] = -f * s + z[None] * c
    Hs[..., 4, 4] = -f * x_c + z[None] * z_c
    HP = np.einsum("Njab,Nbc->Njac", Hs, Q)
    T = 0.5 * np.einsum("Niab,Njba->Nij", HP, HP)
    Rn = R * np.eye(n)[None] * (np.einsum("Nj,Nk->Njk", z_c, z_c) + np.einsum("Nja,Nab,Nkb->Njk", Dz, Q, Dz)) + T
    QHt = np.einsum("Nab,Njb->Naj", Q, H)
    S = np.einsum("Nja,Nak->Njk", H, QHt) + Rn
    y = -(f * x_c - z[None] * z_c) - 0.5 * np.einsum("Njaa->Nj", HP)
    ll = (-0.5 * np.einsum("Nj,Nj->N", y, np.linalg.solve(S, y[..., None])[..., 0]) - 0.5 * np.linalg.slogdet(S)[1]
          + np.log(np.abs(z_c)).sum(axis=1))
    ll = np.where((z_c > 0).all(axis=1), ll, -np.inf)
    K = np.linalg.solve(S, np.transpose(QHt, (0, 2, 1))).transpose(0, 2, 1)
    m = mu + np.einsum("Naj,Nj->Na", K, y)
    IKH = np.eye(6)[None] - np.einsum("Naj,Njb->Nab", K, H)
    C = np.einsum("Nab,Nbc,Ndc->Nad", IKH, Q, IKH) + np.einsum("Naj,Njk,Nbk->Nab", K, Rn, K)
    ratio = np.einsum("Njj->N", T) / (R * (z_c**2).sum(axis=1))
    return m, 0.5 * (C + np.transpose(C, (0, 2, 1))), ll, ratio, Hs.sum(axis=1)


def _gsf_split(W, M, C, Hsum, mask):
    """Components ``mask`` split in 3 (Huber's library) along their whitened Hessian's main direction."""
    w3, mu3, sig3 = SPLIT[3]
    idx = np.flatnonzero(mask)
    L = np.linalg.cholesky(C[idx] + 1e-14 * np.eye(6))
    ev, V = np.linalg.eigh(np.einsum("Nba,Nbc,Ncd->Nad", L, Hsum[idx], L))
    d = np.einsum("Nab,Nb->Na", L, V[np.arange(len(idx)), :, np.argmax(np.abs(ev), axis=1)])
    Cn = C[idx] - (1 - sig3**2) * np.einsum("Na,Nb->Nab", d, d)
    return (np.concatenate([W[~mask], (W[idx, None] * w3[None]).reshape(-1)]),
            np.concatenate([M[~mask], (M[idx, None, :] + mu3[None, :, None] * d[:, None, :]).reshape(-1, 6)]),
            np.concatenate([C[~mask], np.repeat(Cn, 3, axis=0)]))


def _gsf_moments(W, M, C):
    w = W / W.sum()
    m = w @ M
    D = M - m
    D[:, 4] = wrap_angle(D[:, 4])
    return m, np.einsum("k,kij->ij", w, C) + np.einsum("k,ki,kj->ij", w, D, D)


def _gsf_predict(M, C, u, U, dt):
    """The IMU model's EKF prediction of every component at once (the library's, vectorised)."""
    c, s = np.cos(M[:, 4]), np.sin(M[:, 4])
    N = len(M)
    new = np.column_stack([M[:, 0] + M[:, 2] * dt + c * u[0] - s * u[1], M[:, 1] + M[:, 3] * dt + s * u[0] + c * u[1],
                           M[:, 2] + c * u[2] - s * u[3], M[:, 3] + s * u[2] + c * u[3], M[:, 4] + u[4], np.full(N, u[5])])
    F = np.broadcast_to(np.eye(6), (N, 6, 6)).copy()
    F[:, 0, 2] = F[:, 1, 3] = dt
    F[:, 5, 5] = 0.0
    F[:, 0, 4], F[:, 1, 4] = -s * u[0] - c * u[1], c * u[0] - s * u[1]
    F[:, 2, 4], F[:, 3, 4] = -s * u[2] - c * u[3], c * u[2] - s * u[3]
    G = np.zeros((N, 6, 6))
    for b in (0, 2):
        G[:, b, b], G[:, b, b + 1], G[:, b + 1, b], G[:, b + 1, b + 1] = c, -s, s, c
    G[:, 4, 4] = G[:, 5, 5] = 1.0
    Cn = np.einsum("Nab,Nbc,Ndc->Nad", F, C, F) + np.einsum("Nab,bc,Ndc->Nad", G, U, G)
    return new, 0.5 * (Cn + np.transpose(Cn, (0, 2, 1)))


def fly_vgsf(sc, ms, g, rng, vis, up: Updates):
    """The vectorised Gaussian-sum filter (``vgsf``) along one flight, ``fly``'s noise draws."""
    st, N = up.st, len(g)
    x0, h, ptr, m_idx, us, Us = _flight_inputs(ms, g, rng, vis, up)
    W, M, C = np.ones(1), x0[None].copy(), up.st.P0[None].copy()
    xs, Ps = np.empty((N, 6)), np.empty((N, 6, 6))
    for k in range(N):
        if k:
            M, C = _gsf_predict(M, C, us[k - 1], Us[k - 1], st.dt)
        a, b = ptr[k], ptr[k + 1]
        z = h[a:b] + math.sqrt(st.R_px2) * rng.standard_normal(b - a)
        if b > a:
            X = ms.xy[m_idx[a:b]]
            for _ in range(VGSF["depth"]):
                ratio, Hsum = _gsf_terms(M, C, z, X, up.f, st.R_px2)[3:]
                mask = ratio > VGSF["ratio"]
                if not mask.any() or 3 * len(W) > 4 * VGSF["max"]:
                    break
                W, M, C = _gsf_split(W, M, C, Hsum, mask)
            M, C, ll = _gsf_terms(M, C, z, X, up.f, st.R_px2)[:3]
            lw = np.log(W) + (ll if np.isfinite(ll).any() else 0.0)
            W = np.exp(lw - lw.max())
            keep = W > 1e-9
            W, M, C = W[keep] / W[keep].sum(), M[keep], C[keep]
            if len(W) > VGSF["max"]:  # the lightest moment-merged into one
                o = np.argsort(-W)
                top, rest = o[: VGSF["max"] - 1], o[VGSF["max"] - 1 :]
                m, P = _gsf_moments(W[rest], M[rest], C[rest])
                W, M, C = np.append(W[top], W[rest].sum()), np.vstack([M[top], m]), np.concatenate([C[top], P[None]])
        xs[k], Ps[k] = _gsf_moments(W, M, C)
    e = xs - g.s
    e[:, 4] = wrap_angle(e[:, 4])
    nees = np.einsum("ki,ki->k", e, np.linalg.solve(Ps, e[..., None])[..., 0])
    return nees, np.full(N, np.nan), np.diff(ptr), e / np.sqrt(np.einsum("kii->ki", Ps))


def fly_mpf(sc, ms, g, rng, vis, up: Updates, particles: int):
    """The library's marginalised particle filter (``FilterSettings(particles=N)``) on the same
    flight and draws as ``fly``: ``simulate.fly`` itself, its particles on a stream of their own."""
    f = sim_fly(sc, ms, g, replace(up.st, particles=particles, jit=True, second_order=False), rng, visible=vis)
    return f.nees, f.nis, f.n_seen, f.error / np.sqrt(np.einsum("kii->ki", f.P))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=50)
    ap.add_argument("--method", nargs="+", default=["so", "is", "gh", "split3", "split5", "gsf"],
                    choices=["so", "seq", "is", "gh", "split3", "split5", "gsf", "vgsf", "mpf"])
    ap.add_argument("--particles", type=int, default=20000, help="particles of the mpf method")
    ap.add_argument("--flights", nargs="+", default=["room1:2", "room2:2"], metavar="ROOM:J",
                    help="flights as room:index of its [[trajectory]] (default: the two fixed-yaw flights)")
    ap.add_argument("--gsf-ratio", type=float, default=GSF["ratio"], help="split where tr T / tr R a² exceeds this")
    ap.add_argument("--gsf-depth", type=int, default=GSF["depth"], help="splits in 3 per update, at most")
    ap.add_argument("--gsf-max", type=int, default=GSF["max"], help="components kept")
    ap.add_argument("--vgsf-ratio", type=float, default=VGSF["ratio"], help="vgsf: split where tr T / tr R a² exceeds this")
    ap.add_argument("--vgsf-depth", type=int, default=VGSF["depth"], help="vgsf: splits in 3 per update, at most")
    ap.add_argument("--vgsf-max", type=int, default=VGSF["max"], help="vgsf: components kept")
    ap.add_argument("--scale", type=float, default=1.0, metavar="K",
                    help="every uncertainty's σ × K (FilterSettings.scaled; 0.1: the near-linear regime)")
    args = ap.parse_args(argv)
    GSF.update(ratio=args.gsf_ratio, depth=args.gsf_depth, max=args.gsf_max)
    VGSF.update(ratio=args.vgsf_ratio, depth=args.vgsf_depth, max=args.vgsf_max)
    settings = SETTINGS.scaled(args.scale)
    print(f"{args.runs} runs; shares of in-view steps: NEES in / above its band, NIS in; RMS e_i/sqrt(P_ii) [x, y, vx, vy, psi, omega]")
    for method in args.method:
        for spec in args.flights:
            room, j = spec.split(":")
            sc = mo.load_scenario(ROOT / "models" / f"{room}.toml")
            ms = marker_set(sc, read_layout(ROOT / "docs" / "img" / f"layout_{room}.json"))
            g = sample_trajectory(sc.trajectories[int(j)], settings.dt)
            vis = visible_markers(sc, ms, g.xy, g.yaw)
            up = Updates(sc, settings)
            fn = {"mpf": lambda rng: fly_mpf(sc, ms, g, rng, vis, up, args.particles),
                  "vgsf": lambda rng: fly_vgsf(sc, ms, g, rng, vis, up)}.get(method, lambda rng: fly(sc, ms, g, rng, vis, up, method))
            out = [fn(np.random.default_rng([0, r, int(j)])) for r in range(args.runs)]
            nees, nis, seen, z = (np.array(v) for v in zip(*out))
            c = consistency_bands([nees], [nis], [seen])
            rms = np.sqrt((z[:, vis.any(axis=1)] ** 2).mean(axis=(0, 1)))
            nis_in = "  —  " if np.isnan(nis).all() else f"{c['nis_in']:.3f}"
            print(f"{method:<7} {room} {g.name[:26]:<26} NEES in {c['nees_in']:.3f} above {c['nees_above']:.3f} "
                  f"NIS in {nis_in}  rms " + " ".join(f"{v:.2f}" for v in rms), flush=True)


if __name__ == "__main__":
    main()
