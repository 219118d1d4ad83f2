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
its own estimate, Gauss–Newton on the MAP cost (Bell & Cathey 1993; ``ekf_functions.update_function``).
``second_order=True`` makes it the Gaussian second-order filter (Athans, Wishner & Bertolini 1968):
the innovation and S take the measurement's curvature into account, with Hᵢᵢ = ∂²hᵢ/∂s²::

    y_i = z_i − h_i(x⁻) − ½ tr(Hᵢᵢ P⁻)
    S_ij = (H P⁻ Hᵀ)_ij + ½ tr(Hᵢᵢ P⁻ Hⱼⱼ P⁻) + R_ij

— the mean and covariance of h under x ~ N(x⁻, P⁻) to second order (exact for quadratic h), so a
bearing seen with a prior wide against its range no longer counts as a 1 px measurement.
A measurement model with an implicit equation c(s; X, z) = 0 (``models.marker_pixel_implicit``) is
fused as the pseudo-measurement 0 = c with noise (∂c/∂z)·v (``ekf_functions.update_function``): the implicit EKF.

Each step is one fused CasADi Function (one per measurement count n, built on first use and cached)
evaluated through preallocated buffers: no per-call conversion of arguments. On the fast path a
``predict()`` is evaluated lazily, fused with the next ``update`` into one in-place call
(``ekf_functions.step_function``); reading the state in between evaluates it first, so no user sees the difference.
"""
from __future__ import annotations

import numpy as np

from markeropt.errors import LocalizationError
from markeropt.localization.ekf_functions import (Buffered, column_major, gate_function, in_place_safe, measurement_hessian,
                                                  noise_gain, predict_function, step_function, update_function)
from markeropt.localization.models import DIM_X, MeasurementModel, ProcessModel

__all__ = ["ExtendedKalmanFilter"]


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
            raise LocalizationError("second_order=True is the Gaussian second-order EKF update: it needs iterations=1")
        n_u = process.n_u
        self._predict = Buffered(predict_function(process, self.jit))
        # prior (written by predict, read by update) and posterior (the reverse): flat, column-major
        self._pre = self._predict.res[0], self._predict.res[1]
        self._post = self._predict.args[0], self._predict.args[1]
        self._latest = self._post
        self._pending = False  # a predict() not evaluated yet: the next update fuses it (fast path)
        self.x, self.P, self.Q = x, P, Q
        self.U = np.zeros((n_u, n_u)) if U is None else U
        self._pre[0][:], self._pre[1][:] = self._post
        self.R = float(R)
        self._updates: dict[tuple[int, int], Buffered] = {}  # by (n, iterations)
        self._steps: dict[tuple[int, int], Buffered] = {}
        self._fuse = self.fast  # becomes False for models whose fused step cannot run in place
        self._last: Buffered | None = None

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
    P = property(lambda self: column_major(self._state()[1], DIM_X, DIM_X),
                 lambda self, v: column_major(self._state()[1], DIM_X, DIM_X).__setitem__(slice(None), np.reshape(v, (DIM_X, DIM_X))),
                 doc="(6, 6) state covariance (writable in place).")
    Q = property(lambda self: self._inputs(3), _set_Q, doc="(6, 6) process noise.")
    U = property(lambda self: self._inputs(4), _set_U, doc="(n_u, n_u) input (IMU) noise covariance.")
    x_prior = property(lambda self: (self._state(), self._pre[0].copy())[1])
    P_prior = property(lambda self: (self._state(), column_major(self._pre[1], DIM_X, DIM_X).copy())[1])
    x_post = property(lambda self: self._post[0].copy())
    P_post = property(lambda self: column_major(self._post[1], DIM_X, DIM_X).copy())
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

    def _predict_numpy(self, b: Buffered) -> None:
        x, P, u, Q, U = (v[:, 0] if i in (0, 2) else v for i, v in enumerate(b.vin))
        F = np.array(self.process.F(x, u))
        G = np.array(self.process.G(x, u)).reshape(DIM_X, self.process.n_u)
        b.vout[0][:, 0] = np.array(self.process.f(x, u)).reshape(DIM_X)
        b.vout[1][:] = F @ P @ F.T + G @ U @ G.T + Q

    # ------------------------------------------------------------------------------- update
    def _bound_update(self, n: int, it: int) -> Buffered:
        fn = update_function(self.measurement, n, self.jit, it, self._second_order)
        b = self._updates[n, it] = Buffered(fn, share={0: self._pre[0], 1: self._pre[1]})
        # ... and its outputs x, P are the posterior buffers
        b.buf.set_res(0, memoryview(self._post[0]))
        b.buf.set_res(1, memoryview(self._post[1]))
        b.res[0], b.res[1] = self._post
        b.vout[0], b.vout[1] = column_major(self._post[0], DIM_X, 1), column_major(self._post[1], DIM_X, DIM_X)
        b.z = b.args[3]
        b.X_rows = b.args[2].reshape(n, self.measurement.dim_m)  # (n, m) row-major is CasADi's m × n column-major
        b.R_mat = b.vin[4]
        b.R_in = None  # the per-marker variance R·I last written into the R buffer (None: a matrix)
        return b

    def _bound_step(self, n: int, it: int) -> Buffered | None:
        """The fused predict + update for n markers, reading and writing the posterior in place
        (see ``step_function``); None — and no more fusing — if the models do not allow it."""
        fn = step_function(self.process, self.measurement, n, self.jit, it, self._second_order)
        if not in_place_safe(fn):
            self._fuse = False
            return None
        pa = self._predict.args
        b = self._steps[n, it] = Buffered(fn, share={0: self._post[0], 1: self._post[1], 2: pa[2], 3: pa[3], 4: pa[4]},
                                       out={0: self._post[0], 1: self._post[1], 7: self._pre[0], 8: self._pre[1]})
        b.z, b.X_rows, b.R_mat, b.R_in = b.args[6], b.args[5].reshape(n, self.measurement.dim_m), b.vin[7], None
        return b

    def update(self, z, markers, R=None, iterations: int | None = None) -> None:
        """Fuse the measurements ``z`` (n,) of the markers at world points ``markers`` (n, 2).

        With n = 0 (no marker in view) the filter keeps its prediction. ``R`` overrides the
        per-marker variance: a float, or an (n, n) matrix. ``iterations`` (default: the filter's
        ``iterations``) is the number of linearisations: 1 is the EKF, k > 1 the iterated EKF
        (Gauss–Newton on the MAP cost, see ``update_function``).
        """
        meas = self.measurement
        n = len(markers) if meas.dim_z != 1 else len(z)
        if meas.dim_z != 1:
            z = np.reshape(z, -1)
        it = self.iterations if iterations is None else _check_iterations(iterations)
        if self._second_order and it != 1:
            raise LocalizationError("the second-order update is not iterated: iterations must be 1")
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
                b.R_mat[...] = meas.noise_block(n, self.R)
                b.R_in = self.R
        else:
            b.R_mat[:] = meas.noise_block(n, R) if np.ndim(R) == 0 else R
            b.R_in = None
        if self.fast:
            b.run()
        else:
            self._update_numpy(b, it)
        self._pending = False
        self._last = b
        self._latest = self._post

    def gate_distances(self, z, markers, R=None) -> np.ndarray:
        """(n,) each marker's squared Mahalanobis innovation yᵢᵀ Sᵢ⁻¹ yᵢ against the current estimate
        (the prior, after ``predict``): the statistic of a χ² gate with ``dim_z`` degrees of freedom
        per marker. ``z``, ``markers``, ``R`` as for :meth:`update`; nothing in the filter changes."""
        meas = self.measurement
        n = len(markers)
        if n == 0:
            return np.zeros(0)
        Rm = meas.noise_block(n, self.R if R is None else R) if R is None or np.ndim(R) == 0 else np.asarray(R, float)
        x, P = self._state()
        d2 = gate_function(meas, n)(x, column_major(P, DIM_X, DIM_X), np.asarray(markers, float).reshape(n, -1).T,
                                   np.reshape(z, -1), Rm)
        return np.asarray(d2).reshape(n)

    def _update_numpy(self, b: Buffered, iterations: int = 1) -> None:
        meas = self.measurement
        x, P, X, z, Rm = b.vin[0][:, 0], b.vin[1], b.vin[2], b.vin[3][:, 0], b.vin[4]
        bias = 0.0
        if meas.implicit:  # the noise a(s)·v of the pseudo-measurements, a = ∂c/∂z
            gains = [noise_gain(meas)(x, m, zi) for m, zi in zip(X.T, z)]
            a = np.array([float(g[0]) for g in gains])
            E = np.outer(a, a)
            if self._second_order:
                A = np.vstack([np.array(g[1]).reshape(1, DIM_X) for g in gains])
                E = E + A @ P @ A.T
            Rm = Rm * E
        if self._second_order:  # the measurements' curvature under P⁻: a bias, and extra noise
            HP = [np.array(measurement_hessian(meas)(x, m, zi)) @ P for m, zi in zip(X.T, z)]
            bias = np.array([0.5 * np.trace(A) for A in HP])
            Rm = Rm + np.array([[0.5 * np.trace(A @ B) for B in HP] for A in HP])
        eta = x.copy()
        for i in range(iterations):  # Gauss–Newton from η₀ = x⁻ (one pass: the EKF)
            if meas.implicit:  # the pseudo-measurement 0 = c(s; X, z)
                r = -np.array([float(meas.c(eta, m, zi)) for m, zi in zip(X.T, z)])
                H = np.vstack([np.array(meas.c_s(eta, m, zi)).reshape(1, DIM_X) for m, zi in zip(X.T, z)])
            else:
                hx = np.concatenate([np.array(meas.h(eta, m)).reshape(-1) for m in X.T])
                H = np.vstack([np.array(meas.H(eta, m)).reshape(-1, DIM_X) for m in X.T])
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
        raise LocalizationError(f"iterations must be a whole number ≥ 1 (1: the EKF), got {k!r}")
    return int(k)
