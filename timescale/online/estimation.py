"""On-line estimation of the model error from the measured motion and the torque.

The inverse dynamics is linear in the links' dynamic parameters
(:mod:`timescale.robot.regressor`): ``tau = Y(q, q', q'') pi + tau_a + D q'``.  The error
is parametrised by a few numbers ``phi`` (:class:`ParameterMap`), each mapping
linearly into ``pi`` and ``D``:

* ``scale_<link>``: the link's mass and inertia times ``1 + phi`` (the error of the
  paper's lab robot, and of any mis-weighed link);
* ``payload``: a rigid body on the last link, its 10 dynamic parameters (mass, first
  moment ``m c``, inertia about the joint frame) - linear, unlike mass and centre of
  mass; the last link's own scale is then left out (it lies in the payload's span);
* ``friction_<joint>``: viscous friction added to the model's.

The regression is written in joint space, with the measured ``q, q'`` in the
regressor, not in the path-projected form ``tau = a1(s) s'' + a2(s) s'^2 + a3 s' + a4(s)``
evaluated at the reference: the two agree only while the robot is on the path, and a
model error is exactly what moves it off.  The projected coefficients of the estimate,
for re-planning, are the parametric projection (:meth:`timescale.robot.model.Robot.
parametric_projection`) at the estimated parameters.

The estimator is recursive least squares in its Kalman-filter form (a random-walk
model of ``phi``), chosen over gradient (Slotine-Li) adaptation because its gain is
set by the data's own information, not by a tuning gain per parameter, and over
exponential forgetting because forgetting inflates the covariance in every direction
the data do not excite (``P / lambda`` grows without bound when the robot stops,
"estimator windup").  The policy:

* **drift** ``Q`` per sample (:data:`DRIFT_PER_SECOND` of the prior variance per
  second): the estimate can follow a change (a payload picked up) at that rate;
* **bounded covariance**: ``P`` is kept under the prior ``P0`` (eigenvalues clipped),
  so a parameter the data never excite keeps its prior and a bounded gain;
* **excitation gate**: a sample updates only where its regressor carries information
  (``|Y_phi|`` above :data:`EXCITATION_FLOOR` of the largest seen);
* **noise from the data**: the measurement noise is the larger of ``noise_std`` and
  the running RMS of the innovations (:data:`NOISE_WINDOW`), per joint.  The price: a
  sudden change reads as noise for a while (a 2 kg payload picked up is within 6 % after
  0.25 s, against 1 % after 0.12 s with a fixed level; the residuals after the update
  instead of the innovations under-estimate the noise, and the noisy cases below fail
  again).  Measured noise
  on ``q'``, which the differenced ``q''`` amplifies by ``1/dt``, lowers the gain
  instead of being fitted (an outside audit: 1e-3 rad/s of velocity noise took a 3 kg
  payload estimate to 1.1 kg with a fixed ``noise_std``);
* **bounds**: ``phi`` is projected onto its box after each update (a scale stays in
  ``[SCALE_MIN, SCALE_MAX]``, a payload mass in ``[0, payload_max]``).  What a
  controller adopts is further made a rigid body (:meth:`ParameterMap.physical`); the
  filter's own state is not (projecting it at every sample, in the Euclidean metric
  rather than the covariance's, biased a 3 kg payload's estimate to 1.6 kg);
* **torque steps**: for :data:`SETTLING_PERIODS` filter periods after a step of the
  torque above :data:`TORQUE_JUMP` of its limit, samples do not update (measured on
  lab2 at +28 % mass: the reference's arrival alone moved a converged scale by 2.6 %).

``q''`` is not measured: :meth:`RecursiveEstimator.feed` differentiates the measured
``q'`` and low-passes both sides of the (linear) regression equation with the same
second-order filter, so that the filter lag cancels and the differencing noise is cut
above :data:`FILTER_HZ`.
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..codegen.compile import compile_c
from ..errors import TimescaleError
from ..robot.regressor import dynamic_parameters, regressor
from .error_model import ParameterMap

#: random-walk variance per second, as a fraction of the prior variance
DRIFT_PER_SECOND = 1e-3
#: samples whose regressor norm is below this fraction of the largest seen do not update
EXCITATION_FLOOR = 1e-3
#: time constant (s) of the running mean of the squared innovations that sets the
#: measurement noise (never below ``noise_std``)
NOISE_WINDOW = 0.2
#: corner frequency of the low-pass applied to both sides (Hz), damping ratio
FILTER_HZ = 20.0
FILTER_DAMPING = 0.7
#: a torque step larger than this fraction of the limit in one sample (a switch of the
#: profile's s'', the reference's arrival) makes the differenced q'' disagree with the
#: torque for the filter's settling time: those samples do not update
TORQUE_JUMP = 0.02
SETTLING_PERIODS = 1.5


@dataclass
class RecursiveEstimator:
    """RLS in Kalman form over a :class:`ParameterMap` (the policy: module doc).

    ``phi`` (m,) the estimate, ``P`` (m, m) its covariance; ``noise_std`` the torque
    noise expected per joint (N m), which weighs the samples.  ``filter_hz`` (the
    low-pass corner), ``torque_jump`` and ``settling_periods`` (the hold-off after a
    torque step) trade delay for noise: the defaults suit a noisy measured ``q'``; an
    on-line loop that must act within tens of milliseconds on clean data takes a higher
    corner (:class:`timescale.simulation.adaptive.Adaptation`).  ``held_torque``: each sample's
    torque was held until the next (a digital controller): :meth:`feed` pairs the central
    difference of ``q'`` with the mean of the two torques held over its window.
    ``native``: run the per-sample loop of :meth:`feed` in C (``rls_kernel.c``, where a C
    compiler is found); False: the numpy loop, its twin (the same to round-off).
    """

    params: ParameterMap
    dt: float
    noise_std: float = 0.05
    filter_hz: float = FILTER_HZ
    torque_jump: float = TORQUE_JUMP
    settling_periods: float = SETTLING_PERIODS
    held_torque: bool = False
    native: bool = True
    phi: np.ndarray = field(init=False)
    P: np.ndarray = field(init=False)
    updates: int = field(default=0, init=False)
    _largest: float = field(default=0.0, init=False)

    def __post_init__(self) -> None:
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise TimescaleError(f"dt {self.dt!r}: expected a sample period > 0 (s)")
        if not (np.isfinite(self.noise_std) and self.noise_std > 0):
            raise TimescaleError(f"noise_std {self.noise_std!r}: expected a torque noise "
                                 "> 0 (N m)")
        for name in ("filter_hz", "torque_jump", "settling_periods"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise TimescaleError(f"{name} {value!r}: expected a finite number > 0")
        if self.filter_hz >= 0.5 / self.dt:
            raise TimescaleError(f"filter_hz {self.filter_hz!r}: expected a corner below the "
                                 f"Nyquist frequency {0.5 / self.dt:g} Hz")
        self.phi = np.zeros(self.params.size)
        self.noise_var = np.full(self.params.robot.n, self.noise_std**2)
        self._forget = min(1.0, self.dt / NOISE_WINDOW)
        self.P0 = np.diag(self.params.prior_std**2)
        self.P = self.P0.copy()
        self.Q = self.P0 * DRIFT_PER_SECOND * self.dt
        self._regressor = regressor(self.params.robot.tree)
        self._pi0 = dynamic_parameters(self.params.robot.tree)

    def rows(self, q: np.ndarray, v: np.ndarray, a: np.ndarray,
             tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The regression ``z = H phi`` of one sample (or of N): ``H`` (n, m), ``z`` (n,)
        with ``z = tau - Y pi0 - tau_a - D0 q'``."""
        y, tau_a = self._regressor(q, v, a)
        pm = self.params
        h = y @ pm.b_pi + v[..., None] * pm.b_d
        z = tau - y @ self._pi0 - tau_a - pm.robot.damping * v
        return h, z

    def update(self, h: np.ndarray, z: np.ndarray, use: bool = True) -> None:
        """One filtered sample ``z = H phi + noise`` (``H`` (n, m), ``z`` (n,)); ``use``
        False: time passes (drift, bounds) but the sample does not update."""
        self.P = self.P + self.Q
        size = float(np.abs(h).max())
        self._largest = max(self._largest, size)
        if use and size > EXCITATION_FLOOR * self._largest and size > 0:
            innovation = z - h @ self.phi
            self.noise_var = np.maximum(
                (1 - self._forget) * self.noise_var + self._forget * innovation**2,
                self.noise_std**2)
            s = h @ self.P @ h.T + np.diag(self.noise_var)
            gain = np.linalg.solve(s, h @ self.P).T
            self.phi = self.phi + gain @ innovation
            self.P = self.P - gain @ h @ self.P
            self.updates += 1
        self.P = _clipped(0.5 * (self.P + self.P.T), self.P0)
        self.phi = np.clip(self.phi, self.params.lower, self.params.upper)

    def run(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Feed a record sampled every ``dt``: ``q, v, tau`` (N, n) measured positions,
        velocities and applied torques.  Returns the estimate after each sample (N, m).

        :meth:`feed` of the whole record, its last sample included (``q''`` there the
        backward difference, as ``np.gradient``'s), with the filters started afresh at
        its first sample; the estimate itself carries over from earlier calls."""
        self._reset_stream()
        try:
            return self.feed(q, v, tau, last=True)
        finally:
            self._reset_stream()

    def feed(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray,
             last: bool = False) -> np.ndarray:
        """Feed the next samples (N, n) of a stream, in pieces of any length; returns the
        estimate after each sample processed (N, m).

        Sample ``k`` is processed when sample ``k + 1`` arrives (its ``q''`` is the central
        difference of the measured ``q'``; the stream's first sample one-sided): the
        estimate lags the stream by one sample.  ``last``: the stream ends with this piece,
        and its last sample is processed too (the backward difference).  Both sides of
        ``z = H phi`` are low-passed with the same filter (module doc); the filters and the
        hold-off carry over between pieces."""
        q, v, tau = (np.atleast_2d(np.asarray(x, float)) for x in (q, v, tau))
        n = self.params.robot.n
        if not (q.shape == v.shape == tau.shape and q.shape[1] == n):
            raise TimescaleError(f"feed: q, v, tau must be (N, {n}) each, got {q.shape}, "
                                 f"{v.shape}, {tau.shape}")
        st = self._stream
        # the samples held back (the last two seen) and the new ones, as one record
        first = not st["started"]
        Q, V, T = (np.vstack([held, new]) for held, new in
                   zip(st["held"] or (np.zeros((0, n)),) * 3, (q, v, tau)))
        if last and Q.shape[0] < 2:
            raise TimescaleError(f"run: a record of {Q.shape[0]} sample(s): expected at least "
                                 "2 (q'' is a difference of q')")
        # processed now: every sample with a successor (and the last one at the end), but
        # those processed already
        start = 0 if first else 1
        stop = Q.shape[0] if last else Q.shape[0] - 1
        if stop <= start:
            st["held"] = (Q[-2:], V[-2:], T[-2:])
            return np.zeros((0, self.params.size))
        k = np.arange(start, stop)
        # central differences; one-sided at the record's ends, as np.gradient
        ahead, behind = np.minimum(k + 1, Q.shape[0] - 1), np.maximum(k - 1, 0)
        a = (V[ahead] - V[behind]) / ((ahead - behind)[:, None] * self.dt)
        jumps = np.ones(k.size, bool)  # the first sample: the filters start up
        later = k > 0
        jumps[later] = (np.abs(T[k[later]] - T[k[later] - 1])
                        > self.torque_jump * self.params.robot.torque_limits).any(axis=1)
        # the torque behind the central difference: the sample's, or under a zero-order
        # hold (a digital controller) the mean of the two held over its window
        torque = 0.5 * (T[behind] + T[k]) if self.held_torque else T[k]
        h, z = self.rows(Q[k], V[k], a, torque)
        hold = self.hold
        if self.native and _kernel() is not None:
            out = self._feed_c(h, z, jumps, hold, st)
        else:
            out = np.empty((k.size, self.params.size))
            for i in range(k.size):
                hf, zf = st["filter_h"].step(h[i]), st["filter_z"].step(z[i])
                st["quiet"] = 0 if jumps[i] else st["quiet"] + 1
                self.update(hf, zf, use=st["quiet"] > hold)
                out[i] = self.phi
        st["started"] = True
        st["held"] = (Q[-2:], V[-2:], T[-2:])
        return out

    def _feed_c(self, h, z, jumps, hold, st) -> np.ndarray:
        """The per-sample loop of :meth:`feed` in C (``rls_kernel.c``), on the same state."""
        n, m = self.params.robot.n, self.params.size
        N = h.shape[0]
        fh, fz = st["filter_h"], st["filter_z"]
        for f, shape in ((fh, (n, m)), (fz, (n,))):
            if f.state is None:
                f.state = np.zeros((4, *shape))
                f.fresh = True
        started = np.array([0.0 if fh.fresh else 1.0, 0.0 if fz.fresh else 1.0])
        state = {"quiet": np.array([float(st["quiet"])]),
                 "largest": np.array([self._largest]), "updates": np.array([float(self.updates)])}
        self.phi = np.ascontiguousarray(self.phi, float)
        self.P = np.ascontiguousarray(self.P, float)
        self.noise_var = np.ascontiguousarray(self.noise_var, float)
        c = self.kernel_constants()
        out = np.empty((N, m))
        arrays = [np.ascontiguousarray(h, float), np.ascontiguousarray(z, float),
                  np.ascontiguousarray(jumps, float), c["filter"]]
        inout = [fh.state, fz.state, started, state["quiet"], self.phi, self.P, self.noise_var,
                 state["largest"], state["updates"]]
        const = [c["Q"], c["w"], c["lower"], c["upper"], c["consts"]]
        flag = _kernel().ts_rls_feed(N, n, m, *(a.ctypes.data for a in arrays), hold,
                                     *(a.ctypes.data for a in inout),
                                     *(a.ctypes.data for a in const), out.ctypes.data)
        if flag:
            raise TimescaleError(f"estimator: the innovation covariance lost its "
                                 f"definiteness (C kernel status {flag})")
        fh.fresh = fz.fresh = False
        st["quiet"] = int(state["quiet"][0])
        self._largest = float(state["largest"][0])
        self.updates = int(state["updates"][0])
        return out

    @property
    def hold(self) -> int:
        """Samples after a torque step that do not update (``settling_periods`` of the
        filter's corner)."""
        return int(np.ceil(self.settling_periods / (self.filter_hz * self.dt)))

    def kernel_constants(self) -> dict[str, np.ndarray]:
        """The constants of ``rls_kernel.c``'s loop, as contiguous float arrays: ``filter``
        (b0, b1, b2, a1, a2), ``Q`` (m, m), ``w`` = sqrt(diag P0) (m,), ``lower``, ``upper``
        (m,), ``consts`` (excitation floor, forgetting, noise_std^2)."""
        f = _LowPass(self.dt, self.filter_hz)
        return {"filter": np.array([*f.b, f.a1, f.a2]),
                "Q": np.ascontiguousarray(self.Q, float), "w": np.sqrt(np.diag(self.P0)),
                "lower": np.ascontiguousarray(self.params.lower, float),
                "upper": np.ascontiguousarray(self.params.upper, float),
                "consts": np.array([EXCITATION_FLOOR, self._forget, self.noise_std**2])}

    def _reset_stream(self) -> None:
        self.__dict__.pop("_stream_state", None)

    @property
    def _stream(self) -> dict:
        if "_stream_state" not in self.__dict__:
            self.__dict__["_stream_state"] = {
                "held": None, "started": False, "quiet": 0,
                "filter_h": _LowPass(self.dt, self.filter_hz),
                "filter_z": _LowPass(self.dt, self.filter_hz)}
        return self.__dict__["_stream_state"]


class _LowPass:
    """Second-order low-pass (:data:`FILTER_HZ` by default, :data:`FILTER_DAMPING`, unit DC
    gain), discretised by the bilinear transform, one sample at a time (started at the
    first sample)."""

    def __init__(self, dt: float, hz: float = FILTER_HZ) -> None:
        w = 2 * np.pi * hz
        k = 2 / dt
        zeta = FILTER_DAMPING
        a0 = k * k + 2 * zeta * w * k + w * w
        self.b = np.array([w * w, 2 * w * w, w * w]) / a0
        self.a1 = (2 * w * w - 2 * k * k) / a0
        self.a2 = (k * k - 2 * zeta * w * k + w * w) / a0
        self.state: np.ndarray | None = None  # (4, ...): x1, x2, y1, y2
        self.fresh = True                      # not started: the first sample fills it

    def step(self, x: np.ndarray) -> np.ndarray:
        if self.fresh:
            self.state = np.array([x, x, x, x], dtype=float)
            self.fresh = False
        x1, x2, y1, y2 = self.state
        b = self.b
        y = b[0] * x + b[1] * x1 + b[2] * x2 - self.a1 * y1 - self.a2 * y2
        self.state = np.array([x, x1, y, y1])
        return y


_KERNEL: list = []


def _kernel():
    """The estimator's C loop (``rls_kernel.c``), or None without a C compiler."""
    if not _KERNEL:
        lib = compile_c(Path(__file__).with_name("rls_kernel.c"))
        if lib is not None:
            lib.ts_rls_feed.restype = ctypes.c_int
            lib.ts_rls_feed.argtypes = ([ctypes.c_longlong] * 3 + [ctypes.c_void_p] * 4
                                        + [ctypes.c_longlong] + [ctypes.c_void_p] * 15)
        _KERNEL.append(lib)
    return _KERNEL[0]


def _clipped(P: np.ndarray, P0: np.ndarray) -> np.ndarray:
    """``P`` with its eigenvalues clipped to the largest of ``P0`` and, in the metric of
    ``P0``, to 1: the covariance never exceeds the prior."""
    w = np.sqrt(np.diag(P0))
    scaled = P / np.outer(w, w)
    if np.abs(scaled).sum(axis=1).max() <= 1.0:  # Gershgorin: every eigenvalue <= 1
        return P
    vals, vecs = np.linalg.eigh(scaled)
    if vals.max() <= 1.0:
        return P
    scaled = (vecs * np.minimum(vals, 1.0)) @ vecs.T
    return scaled * np.outer(w, w)
