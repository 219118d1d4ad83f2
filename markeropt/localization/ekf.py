"""The extended Kalman filter of the localisation system (paper eqs. 18–22), with filterpy's names.

Predict (eqs. 18–19)::

    x⁻ = f(x, u)
    P⁻ = F P Fᵀ + G U Gᵀ + Q            F = ∂f/∂s, G = ∂f/∂u, U the input noise (IMU only)

Update with the n markers in view (eqs. 20–22, n varies from step to step)::

    y = z − h(x⁻)                        wrapped to (−π, π] for angular measurements
    S = H P⁻ Hᵀ + R
    K = P⁻ Hᵀ S⁻¹                        the paper's gain G_k (eq. 20)
    x = x⁻ + K y                         (eq. 21)
    P = (I − K H) P⁻ (I − K H)ᵀ + K R Kᵀ  Joseph form of eq. 22

``iterations=k`` (k > 1) makes it the iterated EKF: the update re-linearised k − 1 more times at
its own estimate, Gauss–Newton on the MAP cost (Bell & Cathey 1993; ``_update_function``).
``second_order=True`` makes it the Gaussian second-order filter (Athans, Wishner & Bertolini 1968):
the innovation and S take the measurement's curvature into account, with Hᵢᵢ = ∂²hᵢ/∂s²::

    y_i = z_i − h_i(x⁻) − ½ tr(Hᵢᵢ P⁻)
    S_ij = (H P⁻ Hᵀ)_ij + ½ tr(Hᵢᵢ P⁻ Hⱼⱼ P⁻) + R_ij

— the mean and covariance of h under x ~ N(x⁻, P⁻) to second order (exact for quadratic h), so a
bearing seen with a prior wide against its range no longer counts as a 1 px measurement.
A measurement model with an implicit equation c(s; X, z) = 0 (``models.marker_pixel_implicit``) is
fused as the pseudo-measurement 0 = c with noise (∂c/∂z)·v (``_update_function``): the implicit EKF.

Each step is one fused CasADi Function (one per measurement count n, built on first use and cached)
evaluated through preallocated buffers: no per-call conversion of arguments. On the fast path a
``predict()`` is evaluated lazily, fused with the next ``update`` into one in-place call
(``_step_function``); reading the state in between evaluates it first, so no user sees the difference.
"""
from __future__ import annotations

from functools import lru_cache

import casadi as ca
import numpy as np

from markeropt.localization.models import DIM_X, MeasurementModel, ProcessModel

__all__ = ["ExtendedKalmanFilter"]


class _Buffered:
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
        self.vin = [_mat(a, *fn.size_in(i)) for i, a in enumerate(self.args)]
        self.vout = [_mat(r, *fn.size_out(i)) for i, r in enumerate(self.res)]


def _mat(flat: np.ndarray, rows: int, cols: int) -> np.ndarray:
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
def _predict_function(process: ProcessModel, jit: bool = False) -> ca.Function:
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
def _hessian(meas: MeasurementModel) -> ca.Function:
    """(s, X, z) -> (6, 6) ∂²/∂s² of one marker's h (z unused) or, for an implicit model, of its c,
    by CasADi's algorithmic differentiation."""
    z = meas.sym_z if meas.implicit else ca.SX.sym("z")
    expr = meas.c_expr if meas.implicit else meas.expr
    return ca.Function("Hxx", [meas.sym_s, meas.sym_m, z], [ca.hessian(expr, meas.sym_s)[0]], ["s", "X", "z"], ["Hxx"])


@lru_cache(maxsize=None)
def _noise_gain(meas: MeasurementModel) -> ca.Function:
    """(s, X, z) -> (a, ∂a/∂s) of an implicit model, a = ∂c/∂z: the measurement noise v enters c as
    a·v, so the pseudo-measurement's noise variance is R·a(s)², a function of the state."""
    a = ca.jacobian(meas.c_expr, meas.sym_z)
    return ca.Function("a", [meas.sym_s, meas.sym_m, meas.sym_z], [a, ca.jacobian(a, meas.sym_s)], ["s", "X", "z"], ["a", "a_s"])


def _second_order_terms(meas: MeasurementModel, x, P, X, z, n: int):
    """(b, T) of the Gaussian second-order filter at (x, P) for the n markers X (2, n) measured as
    z (n,): b_i = ½ tr(Hᵢᵢ P), T_ij = ½ tr(Hᵢᵢ P Hⱼⱼ P) — the bias of h (or c) and its extra covariance."""
    hess = _hessian(meas)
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
    gain = _noise_gain(meas)
    parts = [gain(x, X[:, j], z[j]) for j in range(n)]
    a = ca.vertcat(*[p[0] for p in parts])
    E = a @ a.T
    if second_order:
        A = ca.vertcat(*[p[1] for p in parts])
        E = E + A @ P @ A.T
    return R * E


@lru_cache(maxsize=None)
def _update_function(meas: MeasurementModel, n: int, jit: bool = False, iterations: int = 1,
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
    X, z, R_in = ca.SX.sym("X", 2, n), ca.SX.sym("z", n), ca.SX.sym("R", n, n)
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
def _step_function(process: ProcessModel, meas: MeasurementModel, n: int, jit: bool = False,
                   iterations: int = 1, second_order: bool = False) -> ca.Function:
    """predict then update with n markers, one Function: (x, P, u, Q, U, X, z, R) ->
    (x_post, P_post, y, S, K, H, NIS, x_prior, P_prior).

    The filter evaluates it *in place* — x_post, P_post written over the x, P they are computed
    from — which is sound because the virtual machine reads each input entry before it writes any
    output that depends on it, and every output entry depends on the input at its own place (or
    that input entry is never read: the lower triangle of P). ``_in_place_safe`` checks this
    structurally for the given models.
    """
    pf, uf = _predict_function(process), _update_function(meas, n, False, iterations, second_order)  # one cache key
    ins = pf.sx_in() + uf.sx_in()[2:]
    x_prior, P_prior = pf.call(ins[:5])
    outs = uf.call([x_prior, P_prior] + ins[5:])
    return _compile(ca.Function(
        uf.name().replace("update", "step"), ins, outs + [x_prior, P_prior], ["x", "P", "u", "Q", "U", "X", "z", "R"],
        ["x_post", "P_post", "y", "S", "K", "H", "nis", "x_prior", "P_prior"],
    ), jit)


def _in_place_safe(fn: ca.Function) -> bool:
    """Whether outputs 0, 1 of ``fn`` may overwrite inputs 0, 1: each output entry depends on the
    input entry at its own place, or that input entry is unused (see ``_step_function``)."""
    for k in (0, 1):
        dep = np.array(ca.DM(fn.jac_sparsity(k, k), 1)).astype(bool)  # d out_k / d in_k
        used = dep.any(axis=0)
        if not all(dep[i, i] or not used[i] for i in range(dep.shape[0])):
            return False
    return True


class ExtendedKalmanFilter:
    """EKF over the state s = [x, y, vx, vy, ψ, ω] (eq. 23) with a measurement vector of varying size.

    Parameters
    ----------
    process : ProcessModel
        :func:`~markeropt.localization.models.constant_velocity` (the paper's) or
        :func:`~markeropt.localization.models.imu_driven`.
    measurement : MeasurementModel
        :func:`~markeropt.localization.models.marker_pixel` (the paper's eq. 25), ``marker_bearing``,
        or ``marker_pixel_implicit`` (the same pixel fused through its implicit equation).
    x : (6,) initial estimate.  P : (6, 6) its covariance (the paper's P0); covariances are symmetric,
        and the fused update reads only the upper triangle of P.
    Q : (6, 6) process noise.  R : float, variance of one marker's measurement (the paper: 1 px²).
    U : (n_u, n_u) input noise covariance (IMU model only).
    fast : evaluate the fused CasADi steps through preallocated buffers (default); False runs the
        same algebra in numpy around ordinary CasADi calls (the reference the tests compare against).
    jit : compile the fused steps to machine code (CasADi JIT, needs a C compiler; about 1 s per
        measurement count on first use), instead of CasADi's virtual machine.
    iterations : linearisations per update: 1 (default) is the EKF, k > 1 the iterated EKF — k
        Gauss–Newton steps on the MAP cost of the update, prior term included (Bell & Cathey 1993).
    second_order : the Gaussian second-order update (module docstring; needs ``iterations=1``):
        the measurements' curvature under P⁻ corrects the innovation and joins S.

    Attributes
    ----------
    x : (6,) state estimate.  P : (6, 6) covariance.  Q, R, U as above.
    x_prior, P_prior : after the last ``predict()``.  x_post, P_post : after the last ``update()``.
    y : (n,) innovation, S : (n, n) its covariance, K : (6, n) gain, H : (n, 6) Jacobian, nis : yᵀS⁻¹y
        — of the last update with n ≥ 1 markers (for an implicit model: of the pseudo-measurement).

    Notes
    -----
    The prior and the posterior live in two buffers: ``predict`` reads the posterior and writes the
    prior, ``update`` the reverse, so a step moves no data in Python. ``x`` and ``P`` are the
    latest of the two (writable in place); ``x_prior`` and friends return copies.

    References
    ----------
    R. Labbe, *Kalman and Bayesian Filters in Python* (filterpy), ch. 11. Y. Bar-Shalom, X. R. Li,
    T. Kirubarajan, *Estimation with Applications to Tracking and Navigation*, Wiley 2001, §5.2, §10.3; B. M. Bell, F. W. Cathey, "The iterated Kalman filter update as a Gauss–Newton method",
    IEEE Trans. Automatic Control 38(2), 1993; M. Athans, R. P. Wishner, A. Bertolini, "Suboptimal
    state estimation for continuous-time nonlinear systems from discrete noisy measurements",
    IEEE Trans. Automatic Control 13(5), 1968; S. Soatto, R. Frezza, P. Perona, "Motion estimation via
    dynamic vision", IEEE Trans. Automatic Control 41(3), 1996 (the implicit EKF).
    """

    def __init__(self, process: ProcessModel, measurement: MeasurementModel, x, P, Q, R: float = 1.0, U=None, *,
                 fast: bool = True, jit: bool = False, iterations: int = 1, second_order: bool = False):
        self.process, self.measurement, self.fast, self.jit = process, measurement, bool(fast), bool(jit)
        self.iterations = _check_iterations(iterations)
        self._second_order = bool(second_order)
        if self._second_order and self.iterations != 1:
            raise ValueError("second_order=True is the Gaussian second-order EKF update: it needs iterations=1")
        n_u = process.n_u
        self._predict = _Buffered(_predict_function(process, self.jit))
        # prior (written by predict, read by update) and posterior (the reverse): flat, column-major
        self._pre = self._predict.res[0], self._predict.res[1]
        self._post = self._predict.args[0], self._predict.args[1]
        self._latest = self._post
        self._pending = False  # a predict() not evaluated yet: the next update fuses it (fast path)
        self.x, self.P, self.Q = x, P, Q
        self.U = np.zeros((n_u, n_u)) if U is None else U
        self._pre[0][:], self._pre[1][:] = self._post
        self.R = float(R)
        self._updates: dict[tuple[int, int], _Buffered] = {}  # by (n, iterations)
        self._steps: dict[tuple[int, int], _Buffered] = {}
        self._fuse = self.fast  # becomes False for models whose fused step cannot run in place
        self._last: _Buffered | None = None

    second_order = property(lambda self: self._second_order, doc="Gaussian second-order update (read-only).")

    # -------------------------------------------------------------------------- the state
    def _state(self):
        if self._pending:
            self._flush()
        return self._latest

    def _set_Q(self, v):
        if self._pending:
            self._flush()
        self._predict.vin[3][:] = v

    def _set_U(self, v):
        if self._pending:
            self._flush()
        self._predict.vin[4][:] = v

    def _inputs(self, i):
        if self._pending:  # a pending predict reads Q, U: flush before they can be changed in place
            self._flush()
        return self._predict.vin[i]

    def _get_x(self):
        if self._pending:
            self._flush()
        return self._latest[0]

    x = property(_get_x, lambda self, v: self._state()[0].__setitem__(slice(None), np.reshape(v, DIM_X)),
                 doc="(6,) state estimate, the latest of prior and posterior (writable in place).")
    P = property(lambda self: _mat(self._state()[1], DIM_X, DIM_X),
                 lambda self, v: _mat(self._state()[1], DIM_X, DIM_X).__setitem__(slice(None), np.reshape(v, (DIM_X, DIM_X))),
                 doc="(6, 6) state covariance (writable in place).")
    Q = property(lambda self: self._inputs(3), _set_Q, doc="(6, 6) process noise.")
    U = property(lambda self: self._inputs(4), _set_U, doc="(n_u, n_u) input (IMU) noise covariance.")
    x_prior = property(lambda self: (self._state(), self._pre[0].copy())[1])
    P_prior = property(lambda self: (self._state(), _mat(self._pre[1], DIM_X, DIM_X).copy())[1])
    x_post = property(lambda self: self._post[0].copy())
    P_post = property(lambda self: _mat(self._post[1], DIM_X, DIM_X).copy())
    y = property(lambda self: None if self._last is None else self._last.vout[2][:, 0].copy(), doc="(n,) last innovation.")
    S = property(lambda self: None if self._last is None else self._last.vout[3].copy(), doc="(n, n) its covariance.")
    K = property(lambda self: None if self._last is None else self._last.vout[4].copy(), doc="(6, n) last gain.")
    H = property(lambda self: None if self._last is None else self._last.vout[5].copy(), doc="(n, 6) last Jacobian.")
    nis = property(lambda self: float("nan") if self._last is None else float(self._last.res[6][0]),
                   doc="normalised innovation squared yᵀ S⁻¹ y of the last update.")

    def reset(self, x, P) -> None:
        """Start again from estimate ``x`` and covariance ``P`` (keeps the compiled, bound steps:
        binding a step to its buffers costs ~0.3 ms, a step a few µs)."""
        self._pending = False
        self._latest = self._post
        self.x, self.P = x, P
        self._pre[0][:], self._pre[1][:] = self._post
        self._last = None

    # ------------------------------------------------------------------------------ predict
    def predict(self, u=None) -> None:
        """x⁻ = f(x, u), P⁻ = F P Fᵀ + G U Gᵀ + Q (eqs. 18–19). ``u`` is the IMU input, if any.

        On the fast path the prediction is evaluated when it is first needed: by the next
        ``update``, fused with it into one CasADi call, or by reading ``x``, ``P``, ``x_prior``,
        ``P_prior``, ``Q`` or ``U`` — the result is the same, one call and some Python are saved.
        """
        if self._pending:  # predicting twice in a row
            self._flush()
        if self._latest is not self._post:  # the prior becomes the input
            self._post[0][:], self._post[1][:] = self._pre
            self._latest = self._post
        if u is not None:
            self._predict.args[2][...] = u
        if self._fuse:
            self._pending = True
        elif self.fast:
            self._predict.run()
            self._latest = self._pre
        else:
            self._predict_numpy(self._predict)
            self._latest = self._pre

    def _flush(self) -> None:
        """Evaluate the pending prediction (posterior buffers → prior buffers)."""
        self._pending = False
        self._predict.run()
        self._latest = self._pre

    def _predict_numpy(self, b: _Buffered) -> None:
        x, P, u, Q, U = (v[:, 0] if i in (0, 2) else v for i, v in enumerate(b.vin))
        F = np.array(self.process.F(x, u))
        G = np.array(self.process.G(x, u)).reshape(DIM_X, self.process.n_u)
        b.vout[0][:, 0] = np.array(self.process.f(x, u)).reshape(DIM_X)
        b.vout[1][:] = F @ P @ F.T + G @ U @ G.T + Q

    # ------------------------------------------------------------------------------- update
    def _bound_update(self, n: int, it: int) -> _Buffered:
        fn = _update_function(self.measurement, n, self.jit, it, self._second_order)
        b = self._updates[n, it] = _Buffered(fn, share={0: self._pre[0], 1: self._pre[1]})
        # ... and its outputs x, P are the posterior buffers
        b.buf.set_res(0, memoryview(self._post[0]))
        b.buf.set_res(1, memoryview(self._post[1]))
        b.res[0], b.res[1] = self._post
        b.vout[0], b.vout[1] = _mat(self._post[0], DIM_X, 1), _mat(self._post[1], DIM_X, DIM_X)
        b.z = b.args[3]
        b.X_rows = b.args[2].reshape(n, 2)  # (n, 2) row-major is CasADi's 2 × n column-major
        b.R_mat = b.vin[4]
        b.R_in = None  # the per-marker variance R·I last written into the R buffer (None: a matrix)
        return b

    def _bound_step(self, n: int, it: int) -> _Buffered | None:
        """The fused predict + update for n markers, reading and writing the posterior in place
        (see ``_step_function``); None — and no more fusing — if the models do not allow it."""
        fn = _step_function(self.process, self.measurement, n, self.jit, it, self._second_order)
        if not _in_place_safe(fn):
            self._fuse = False
            return None
        pa = self._predict.args
        b = self._steps[n, it] = _Buffered(fn, share={0: self._post[0], 1: self._post[1], 2: pa[2], 3: pa[3], 4: pa[4]},
                                       out={0: self._post[0], 1: self._post[1], 7: self._pre[0], 8: self._pre[1]})
        b.z, b.X_rows, b.R_mat, b.R_in = b.args[6], b.args[5].reshape(n, 2), b.vin[7], None
        return b

    def update(self, z, markers, R=None, iterations: int | None = None) -> None:
        """Fuse the measurements ``z`` (n,) of the markers at world points ``markers`` (n, 2).

        With n = 0 (no marker in view) the filter keeps its prediction. ``R`` overrides the
        per-marker variance: a float, or an (n, n) matrix. ``iterations`` (default: the filter's
        ``iterations``) is the number of linearisations: 1 is the EKF, k > 1 the iterated EKF
        (Gauss–Newton on the MAP cost, see ``_update_function``).
        """
        n = len(z)
        it = self.iterations if iterations is None else _check_iterations(iterations)
        if self._second_order and it != 1:
            raise ValueError("the second-order update is not iterated: iterations must be 1")
        if n == 0:
            if self._pending:
                self._flush()
            if self._latest is not self._post:
                self._post[0][:], self._post[1][:] = self._pre
                self._latest = self._post
            return
        b = None
        if self._pending:  # predict + update in one call, the posterior overwritten in place
            b = self._steps.get((n, it)) or self._bound_step(n, it)
            if b is None:
                self._flush()
        if b is None:
            if self._latest is not self._pre:  # an update without a predict before it
                self._pre[0][:], self._pre[1][:] = self._post
            b = self._updates.get((n, it)) or self._bound_update(n, it)
        b.z[...] = z  # [...] is the cheapest numpy copy into an existing buffer
        b.X_rows[...] = markers
        if R is None:
            if b.R_in != self.R:
                b.R_mat[...] = self.R * np.eye(n)
                b.R_in = self.R
        else:
            b.R_mat[:] = R * np.eye(n) if np.ndim(R) == 0 else R
            b.R_in = None
        if self.fast:
            b.run()
        else:
            self._update_numpy(b, it)
        self._pending = False
        self._last = b
        self._latest = self._post

    def _update_numpy(self, b: _Buffered, iterations: int = 1) -> None:
        meas = self.measurement
        x, P, X, z, Rm = b.vin[0][:, 0], b.vin[1], b.vin[2], b.vin[3][:, 0], b.vin[4]
        bias = 0.0
        if meas.implicit:  # the noise a(s)·v of the pseudo-measurements, a = ∂c/∂z
            gains = [_noise_gain(meas)(x, m, zi) for m, zi in zip(X.T, z)]
            a = np.array([float(g[0]) for g in gains])
            E = np.outer(a, a)
            if self._second_order:
                A = np.vstack([np.array(g[1]).reshape(1, DIM_X) for g in gains])
                E = E + A @ P @ A.T
            Rm = Rm * E
        if self._second_order:  # the measurements' curvature under P⁻: a bias, and extra noise
            HP = [np.array(_hessian(meas)(x, m, zi)) @ P for m, zi in zip(X.T, z)]
            bias = np.array([0.5 * np.trace(A) for A in HP])
            Rm = Rm + np.array([[0.5 * np.trace(A @ B) for B in HP] for A in HP])
        eta = x.copy()
        for i in range(iterations):  # Gauss–Newton from η₀ = x⁻ (one pass: the EKF)
            if meas.implicit:  # the pseudo-measurement 0 = c(s; X, z)
                r = -np.array([float(meas.c(eta, m, zi)) for m, zi in zip(X.T, z)])
                H = np.vstack([np.array(meas.c_s(eta, m, zi)).reshape(1, DIM_X) for m, zi in zip(X.T, z)])
            else:
                hx = np.array([float(meas.h(eta, m)) for m in X.T])
                H = np.vstack([np.array(meas.H(eta, m)).reshape(1, DIM_X) for m in X.T])
                r = z - hx  # y = z − h(x⁻) at i = 0
                if meas.angular:
                    r = np.arctan2(np.sin(r), np.cos(r))
            r = r - bias - H @ (x - eta)
            PHT = P @ H.T
            S = H @ PHT + Rm  # S = H P Hᵀ + R
            K = np.linalg.solve(S, PHT.T).T  # K = P Hᵀ S⁻¹
            if i == 0:
                y, S0 = r, S
            eta = x + K @ r
        IKH = np.eye(DIM_X) - K @ H
        b.vout[0][:, 0] = eta
        b.vout[1][:] = IKH @ P @ IKH.T + K @ Rm @ K.T  # Joseph form
        b.vout[2][:, 0], b.vout[3][:], b.vout[4][:], b.vout[5][:] = y, S0, K, H
        b.res[6][0] = y @ np.linalg.solve(S0, y)


def _check_iterations(k) -> int:
    if int(k) != k or k < 1:
        raise ValueError(f"iterations must be a whole number ≥ 1 (1: the EKF), got {k!r}")
    return int(k)
