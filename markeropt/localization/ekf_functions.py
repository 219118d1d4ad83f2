"""The CasADi Functions of the extended Kalman filter (:mod:`.ekf`), built once per model and cached.

* :func:`predict_function` — the prediction (eqs. 18–19);
* :func:`update_function` — the update with n markers (eqs. 20–22) and its variants: the iterated
  EKF (Gauss–Newton on the MAP cost), the Gaussian second-order update (:func:`measurement_hessian`)
  and the implicit pseudo-measurement of ``models.marker_pixel_implicit`` (:func:`noise_gain`);
* :func:`step_function` — predict and update fused into one Function the filter evaluates in place
  (:func:`in_place_safe` checks that it may);
* :class:`Buffered` — a Function bound once to numpy buffers, evaluated in place by ``run()``.

The formulas are those of the :mod:`.ekf` module docstring.
"""
from __future__ import annotations

from functools import lru_cache

import casadi as ca
import numpy as np

from markeropt.localization.models import DIM_X, MeasurementModel, ProcessModel

__all__ = ["Buffered", "column_major", "predict_function", "measurement_hessian", "noise_gain", "update_function",
           "step_function", "in_place_safe", "gate_function"]


class Buffered:
    """A CasADi Function bound once to numpy arrays: ``run()`` evaluates it in place.

    ``args``/``res`` are flat arrays in CasADi's column-major layout; ``vin``/``vout`` are views of
    them with the Function's shapes. ``share`` (``out``) binds inputs (outputs) to existing flat
    arrays instead.
    """

    def __init__(self, fn: ca.Function, share: dict | None = None, out: dict | None = None):
        share, out = share or {}, out or {}
        self.buf, self.run = fn.buffer()
        self.args = [share.get(i, np.zeros(fn.nnz_in(i))) for i in range(fn.n_in())]
        self.res = [out.get(i, np.zeros(fn.nnz_out(i))) for i in range(fn.n_out())]
        for i, a in enumerate(self.args):
            self.buf.set_arg(i, memoryview(a))
        for i, r in enumerate(self.res):
            self.buf.set_res(i, memoryview(r))
        self.vin = [column_major(a, *fn.size_in(i)) for i, a in enumerate(self.args)]
        self.vout = [column_major(r, *fn.size_out(i)) for i, r in enumerate(self.res)]


def column_major(flat: np.ndarray, rows: int, cols: int) -> np.ndarray:
    """Column-major (CasADi's layout) view of a flat buffer."""
    return flat.reshape(cols, rows).T


def _compile(fn: ca.Function, jit: bool) -> ca.Function:
    """``fn`` with common subexpressions merged, for CasADi's virtual machine, or JIT-compiled to
    machine code (needs a C compiler)."""
    opts = {"cse": True}
    if jit:
        opts.update({"jit": True, "compiler": "shell", "jit_options": {"flags": ["-O2"]}})
    return ca.Function(fn.name(), fn.sx_in(), fn.call(fn.sx_in()), fn.name_in(), fn.name_out(), opts)


def _symmetric(M: ca.SX) -> ca.SX:
    """The symmetric matrix of M's upper triangle: reads (and computes) only that triangle."""
    return ca.triu(M) + ca.triu(M, False).T


@lru_cache(maxsize=None)
def predict_function(process: ProcessModel, jit: bool = False) -> ca.Function:
    """(x, P, u, Q, U) -> (x⁻, P⁻) of eqs. 18–19, one fused Function per process model."""
    x, P_in = ca.SX.sym("x", DIM_X), ca.SX.sym("P", DIM_X, DIM_X)
    u, Q, U = ca.SX.sym("u", process.n_u), ca.SX.sym("Q", DIM_X, DIM_X), ca.SX.sym("U", process.n_u, process.n_u)
    P = _symmetric(P_in)
    F, G = process.F(x, u), process.G(x, u)
    x_prior = process.f(x, u)  # eq. 18
    P_prior = _symmetric(F @ P @ F.T + G @ U @ G.T + Q)  # eq. 19, input noise mapped through G
    return _compile(ca.Function(
        "predict", [x, P_in, u, Q, U], [ca.densify(e) for e in (x_prior, P_prior)],
        ["x", "P", "u", "Q", "U"], ["x_prior", "P_prior"],
    ), jit)


@lru_cache(maxsize=None)
def measurement_hessian(meas: MeasurementModel) -> ca.Function:
    """(s, X, z) -> (6, 6) ∂²/∂s² of one marker's h (z unused) or, for an implicit model, of its c,
    by CasADi's algorithmic differentiation."""
    z = meas.sym_z if meas.implicit else ca.SX.sym("z")
    expr = meas.c_expr if meas.implicit else meas.expr
    return ca.Function("Hxx", [meas.sym_s, meas.sym_m, z], [ca.hessian(expr, meas.sym_s)[0]], ["s", "X", "z"], ["Hxx"])


@lru_cache(maxsize=None)
def noise_gain(meas: MeasurementModel) -> ca.Function:
    """(s, X, z) -> (a, ∂a/∂s) of an implicit model, a = ∂c/∂z: the measurement noise v enters c as
    a·v, so the pseudo-measurement's noise variance is R·a(s)², a function of the state."""
    a = ca.jacobian(meas.c_expr, meas.sym_z)
    return ca.Function("a", [meas.sym_s, meas.sym_m, meas.sym_z], [a, ca.jacobian(a, meas.sym_s)], ["s", "X", "z"], ["a", "a_s"])


def _second_order_terms(meas: MeasurementModel, x, P, X, z, n: int):
    """(b, T) of the Gaussian second-order filter at (x, P) for the n markers X (2, n) measured as
    z (n,): b_i = ½ tr(Hᵢᵢ P), T_ij = ½ tr(Hᵢᵢ P Hⱼⱼ P) — the bias of h (or c) and its extra covariance."""
    hess = measurement_hessian(meas)
    HP = [hess(x, X[:, i], z[i]) @ P for i in range(n)]
    b = ca.vertcat(*[0.5 * ca.trace(A) for A in HP])
    T = [[None] * n for _ in range(n)]
    for i in range(n):
        for j in range(i, n):
            T[i][j] = T[j][i] = 0.5 * ca.sum1(ca.sum2(HP[i] * HP[j].T))  # tr(A B) = Σ A ∘ Bᵀ
    return b, ca.blockcat(T)


def _implicit_noise(meas: MeasurementModel, x, P, X, z, R, n: int, second_order: bool):
    """Covariance of the implicit pseudo-measurements' noise a(s)∘v at the prior (x, P): R ∘ a aᵀ,
    and with ``second_order`` R ∘ (a aᵀ + A P Aᵀ), A = ∂a/∂s — the spread of a(s) under P added as
    a floor where a(x) is small (of order R/f² against H P Hᵀ; H, built from the noisy reading,
    already carries part of it, so it is a margin rather than an exact moment)."""
    gain = noise_gain(meas)
    parts = [gain(x, X[:, j], z[j]) for j in range(n)]
    a = ca.vertcat(*[p[0] for p in parts])
    E = a @ a.T
    if second_order:
        A = ca.vertcat(*[p[1] for p in parts])
        E = E + A @ P @ A.T
    return R * E


@lru_cache(maxsize=None)
def update_function(meas: MeasurementModel, n: int, jit: bool = False, iterations: int = 1,
                     second_order: bool = False) -> ca.Function:
    """(x⁻, P⁻, X, z, R) -> (x, P, y, S, K, H, NIS) of eqs. 20–22 for n markers, one Function per
    (n, iterations, second_order).

    ``iterations`` = k linearisations: k = 1 is the EKF; k > 1 the iterated EKF (Bell & Cathey
    1993), Gauss–Newton on the MAP cost ½‖x − x⁻‖²_{P⁻⁻¹} + ½‖z − h(x)‖²_{R⁻¹} with the prior term,
    unrolled: η₀ = x⁻, and for i = 0 … k−1, H_i = H(η_i), K_i = P⁻H_iᵀ(H_iP⁻H_iᵀ + R)⁻¹,

        η_{i+1} = x⁻ + K_i (z − h(η_i) − H_i (x⁻ − η_i)).

    The estimate is η_k; P comes from the last linearisation (K_{k−1}, H_{k−1}, Joseph form), so
    k = 1 is exactly the EKF. ``y``, ``S`` and the NIS are those of the prior (at η₀ = x⁻: the
    innovation whose distribution the NIS test knows); ``K``, ``H`` those of the last linearisation.

    ``second_order`` (with k = 1): the Gaussian second-order update (module docstring): the bias
    ½ tr(Hᵢᵢ P⁻) leaves the innovation and ½ tr(Hᵢᵢ P⁻ Hⱼⱼ P⁻) joins R — in S, the gain and the
    Joseph form alike, the curvature acting as extra measurement noise.

    An implicit model (``meas.implicit``) is fused as the pseudo-measurement 0 = c(s; X, z) with
    noise a(s)·v (a = ∂c/∂z): the residual is −c(η; X, z), H = ∂c/∂s, and R becomes the noise's
    covariance R ∘ a aᵀ at the prior (``_implicit_noise``; with ``second_order`` its mean under P⁻).
    """
    x, P_in = ca.SX.sym("x", DIM_X), ca.SX.sym("P", DIM_X, DIM_X)
    dz = meas.dim_z
    if dz != 1 and (meas.implicit or second_order):
        raise ValueError(f"the {meas.name} model ({dz} entries per marker) has no implicit or second-order update")
    X, z, R_in = ca.SX.sym("X", meas.dim_m, n), ca.SX.sym("z", dz * n), ca.SX.sym("R", dz * n, dz * n)
    P = _symmetric(P_in)
    R, bias = R_in, 0
    if meas.implicit:
        R = _implicit_noise(meas, x, P, X, z, R_in, n, second_order)
    if second_order:
        bias, T = _second_order_terms(meas, x, P, X, z, n)
        R = R + T
    eta = x
    for i in range(int(iterations)):
        if meas.implicit:  # the pseudo-measurement 0 = c(s; X, z)
            r = -ca.vertcat(*[meas.c(eta, X[:, j], z[j]) for j in range(n)])
            H = ca.vertcat(*[meas.c_s(eta, X[:, j], z[j]) for j in range(n)])
        else:
            hx = ca.vertcat(*[meas.h(eta, X[:, j]) for j in range(n)])
            H = ca.vertcat(*[meas.H(eta, X[:, j]) for j in range(n)])
            r = z - hx  # residual at the linearisation point
            if meas.angular:
                r = ca.atan2(ca.sin(r), ca.cos(r))  # an angle's residual lies in (−π, π]
        r = r - bias
        PHT = P @ H.T
        S = H @ PHT + R  # S = H P Hᵀ + R
        if i:  # the linearised residual z − h(η) − H (x⁻ − η); the same as r at η = x⁻
            r = r - H @ (x - eta)
        W = ca.solve(S, ca.horzcat(PHT.T, r))  # one factorisation of S for the gain and the NIS
        K = W[:, :DIM_X].T  # K = P Hᵀ S⁻¹ (eq. 20), S symmetric
        if i == 0:
            y, S0, nis = r, S, r.T @ W[:, DIM_X]  # normalised innovation squared yᵀ S⁻¹ y
        eta = x + K @ r  # eq. 21 (i = 0), a Gauss–Newton step (i > 0)
    x_post = eta
    # Joseph form (I − KH) P (I − KH)ᵀ + K R Kᵀ: stays positive semi-definite under rounding and is
    # valid for any gain. Taken as AP + (K R − AP Hᵀ) Kᵀ with AP = (I − KH) P and
    # AP Hᵀ = PHᵀ − K (HPHᵀ) = PHᵀ − K (S − R), so that only AP's upper triangle is needed; only the
    # upper triangle is computed, then mirrored (P stays exactly symmetric).
    AP = P - K @ PHT.T  # (I − KH) P
    APHT = PHT - K @ (S - R)  # (I − KH) P Hᵀ
    P_post = _symmetric(AP + (K @ R - APHT) @ K.T)
    name = f"update{n}" + ("" if iterations == 1 else f"_it{iterations}") + ("_so" if second_order else "")
    return _compile(ca.Function(
        name, [x, P_in, X, z, R_in], [ca.densify(e) for e in (x_post, P_post, y, S0, K, H, nis)],
        ["x", "P", "X", "z", "R"], ["x_post", "P_post", "y", "S", "K", "H", "nis"],
    ), jit)


@lru_cache(maxsize=None)
def gate_function(meas: MeasurementModel, n: int) -> ca.Function:
    """(x⁻, P⁻, X, z, R) -> (1, n) the squared Mahalanobis distance yᵢᵀ Sᵢ⁻¹ yᵢ of each marker's own
    innovation, Sᵢ = Hᵢ P⁻ Hᵢᵀ + Rᵢ (Rᵢ the marker's diagonal block of R): the χ² gate's statistic,
    with ``dim_z`` degrees of freedom per marker (Bar-Shalom et al. 2001, §5.4)."""
    x, P_in = ca.SX.sym("x", DIM_X), ca.SX.sym("P", DIM_X, DIM_X)
    dz = meas.dim_z
    X, z, R = ca.SX.sym("X", meas.dim_m, n), ca.SX.sym("z", dz * n), ca.SX.sym("R", dz * n, dz * n)
    P = _symmetric(P_in)
    d2 = []
    for j in range(n):
        sl = slice(j * dz, (j + 1) * dz)
        y = z[sl] - meas.h(x, X[:, j])
        if meas.angular:
            y = ca.atan2(ca.sin(y), ca.cos(y))
        H = meas.H(x, X[:, j])
        S = H @ P @ H.T + R[sl, sl]
        d2.append(y.T @ ca.solve(S, y))
    return _compile(ca.Function(f"gate{n}", [x, P_in, X, z, R], [ca.horzcat(*d2)], ["x", "P", "X", "z", "R"], ["d2"]),
                    False)


@lru_cache(maxsize=None)
def step_function(process: ProcessModel, meas: MeasurementModel, n: int, jit: bool = False,
                   iterations: int = 1, second_order: bool = False) -> ca.Function:
    """predict then update with n markers, one Function: (x, P, u, Q, U, X, z, R) ->
    (x_post, P_post, y, S, K, H, NIS, x_prior, P_prior).

    The filter evaluates it *in place* — x_post, P_post written over the x, P they are computed
    from — which is sound because the virtual machine reads each input entry before it writes any
    output that depends on it, and every output entry depends on the input at its own place (or
    that input entry is never read: the lower triangle of P). ``in_place_safe`` checks this
    structurally for the given models.
    """
    pf, uf = predict_function(process), update_function(meas, n, False, iterations, second_order)  # one cache key
    ins = pf.sx_in() + uf.sx_in()[2:]
    x_prior, P_prior = pf.call(ins[:5])
    outs = uf.call([x_prior, P_prior] + ins[5:])
    return _compile(ca.Function(
        uf.name().replace("update", "step"), ins, outs + [x_prior, P_prior], ["x", "P", "u", "Q", "U", "X", "z", "R"],
        ["x_post", "P_post", "y", "S", "K", "H", "nis", "x_prior", "P_prior"],
    ), jit)


def in_place_safe(fn: ca.Function) -> bool:
    """Whether outputs 0, 1 of ``fn`` may overwrite inputs 0, 1: each output entry depends on the
    input entry at its own place, or that input entry is unused (see ``step_function``)."""
    for k in (0, 1):
        dep = np.array(ca.DM(fn.jac_sparsity(k, k), 1)).astype(bool)  # d out_k / d in_k
        used = dep.any(axis=0)
        if not all(dep[i, i] or not used[i] for i in range(dep.shape[0])):
            return False
    return True
