"""The Kalman filter of the thesis (section 3.2, eqs. 3.9a–d): pure numerics.

The Kalman filter is a pure update function, a small class with ``reset()``/``step()`` for
step-by-step use, and a batch function (the robust method's) that the tests prove equal to
stepping; the thesis kernel steps it per sample with the gains of :func:`gain_table`.

The Kalman filter of chapters 4–5 is block diagonal — [κ, κ̇] and [F_nom, Ḟ_nom] are two
independent constant-velocity models with their own scalar measurement — so the batch pass
filters each 2-state block separately. Its covariance recursion does not depend on the data:
the gains are computed once until they reach their steady state; the state recursion then runs
as a first-order complex IIR per eigenvalue through :func:`scipy.signal.lfilter`, which is
exact up to rounding.

A missing measurement (NaN) *pauses* the filter: neither time nor measurement update happens,
state and covariance are held (a radar dropout under the same track id).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np
from scipy.signal import lfilter

from vahead_cli.arrays import FloatArray


@dataclass(frozen=True, kw_only=True)
class KalmanSettings:
    """The 4-state Kalman filter on [κ, κ̇, F_nom, Ḟ_nom] (eqs. 4.2–4.5, 5.3–5.7).

    Attributes
    ----------
    sample_time_s
        T of the transition matrix [s]; the common clock of the DriveFrame, 20 Hz = the
        radar's 50 ms update (thesis Table 2.1).
    q
        Process noise variances (diagonal Q), eq. (5.4): 1e-8, 1e-4, 1e-4, 1e-3.
    r
        Measurement noise variances (diagonal R), eq. (5.5): 1, 1.
    p0
        Initial covariance diagonal, eq. (5.6): 0.1 each.
    x0
        Initial state, eq. (5.7): zeros.
    """

    sample_time_s: float = 0.05
    q: tuple[float, float, float, float] = (1e-8, 1e-4, 1e-4, 1e-3)
    r: tuple[float, float] = (1.0, 1.0)
    p0: tuple[float, float, float, float] = (0.1, 0.1, 0.1, 0.1)
    x0: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)

    def block(self, index: int) -> CvBlock:
        """The constant-velocity block 0 ([κ, κ̇]) or 1 ([F_nom, Ḟ_nom])."""
        i = 2 * index
        return CvBlock(
            sample_time_s=self.sample_time_s,
            q=(self.q[i], self.q[i + 1]),
            r=self.r[index],
            p0=(self.p0[i], self.p0[i + 1]),
            x0=(self.x0[i], self.x0[i + 1]),
        )


def kalman_with_step(kalman: KalmanSettings, sample_time_s: float) -> KalmanSettings:
    """The Kalman settings with T = ``sample_time_s`` [s] (a track's clock step) when that is a
    valid step other than theirs."""
    dt = sample_time_s
    if np.isfinite(dt) and dt > 0 and abs(dt - kalman.sample_time_s) > 1e-9:
        return replace(kalman, sample_time_s=dt)
    return kalman


@dataclass(frozen=True, kw_only=True)
class CvBlock:
    """One constant-velocity block: state [value, rate], measurement = value."""

    sample_time_s: float
    q: tuple[float, float]
    r: float
    p0: tuple[float, float]
    x0: tuple[float, float]

    @property
    def a(self) -> FloatArray:
        """Transition matrix [[1, T], [0, 1]]."""
        return np.array([[1.0, self.sample_time_s], [0.0, 1.0]])


# --------------------------------------------------------------------------- Kalman, pure


def kalman_update(
    x_pred: FloatArray, p_pred: FloatArray, y: FloatArray, c: FloatArray, r: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Measurement update (3.9c–d): returns the filtered state x̂_k|k and covariance P_k|k."""
    s = c @ p_pred @ c.T + r
    gain = p_pred @ c.T @ np.linalg.inv(s)
    x = x_pred + gain @ (y - c @ x_pred)
    p = p_pred - gain @ c @ p_pred
    return x, p


def kalman_predict(
    x: FloatArray, p: FloatArray, a: FloatArray, q: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Time update (3.9a–b): returns x̂_k+1|k and P_k+1|k."""
    return a @ x, a @ p @ a.T + q


class KalmanFilter:
    """Step-by-step 4-state filter on y = [κ, F_nom]; the reference for the batch pass."""

    def __init__(self, settings: KalmanSettings | None = None) -> None:
        self.settings = settings or KalmanSettings()
        t = self.settings.sample_time_s
        blk = np.array([[1.0, t], [0.0, 1.0]])
        self._a = np.block([[blk, np.zeros((2, 2))], [np.zeros((2, 2)), blk]])
        self._c = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
        self._q = np.diag(self.settings.q)
        self._r = np.diag(self.settings.r)
        self.reset()

    def reset(self) -> None:
        """Back to x̂_1|0 = x0, P_1|0 = P0 (a new target)."""
        self.x_pred = np.array(self.settings.x0, dtype=np.float64)
        self.p_pred = np.diag(self.settings.p0).astype(np.float64)
        self.x = np.full(4, np.nan)

    def step(self, y: FloatArray) -> FloatArray:
        """Filter one measurement [κ, F_nom]; NaN pauses. Returns x̂_k|k (NaN when paused)."""
        y = np.asarray(y, dtype=np.float64)
        if not np.all(np.isfinite(y)):
            self.x = np.full(4, np.nan)
            return self.x
        x, p = kalman_update(self.x_pred, self.p_pred, y, self._c, self._r)
        self.x = x
        self.x_pred, self.p_pred = kalman_predict(x, p, self._a, self._q)
        return x


# --------------------------------------------------------------------------- Kalman, batch


@dataclass
class CvState:
    """Predicted state and covariance of one block before its next measurement.

    ``count`` is the number of measurements filtered since the block's P0: the covariance
    recursion does not depend on the data, so ``p_pred`` is the count-th entry of the block's
    gain table and the batch filter takes its gains from there instead of recomputing them.
    """

    x_pred: FloatArray
    p_pred: FloatArray
    count: int = 0

    def copy(self) -> CvState:
        """An independent copy."""
        return CvState(self.x_pred.copy(), self.p_pred.copy(), self.count)


def cv_initial_state(block: CvBlock) -> CvState:
    """x̂_1|0 = x0, P_1|0 = P0 of one block."""
    return CvState(
        np.array(block.x0, dtype=np.float64), np.diag(block.p0).astype(np.float64), count=0
    )


#: Upper bound on the transient of the gain table [measurements]; the default tuning
#: reaches its steady gain (to 1e-14) after about a thousand.
_MAX_TRANSIENT = 200_000


@lru_cache(maxsize=32)
def gain_table(block: CvBlock) -> tuple[FloatArray, FloatArray]:
    """The data-independent gains of a block from P0 until steady, and the covariances.

    Returns gains (m, 2) — gain k is used for the (k+1)-th measurement, the last one from
    then on — and the predicted covariances (m + 1, 2, 2): entry k after k measurements,
    the last one the steady state (the Riccati fixed point). The recursion is the
    Kalman filter's (3.9), so the entries are those a filter started at P0 goes through.
    """
    a = block.a
    q = np.diag(block.q)
    p = np.diag(block.p0).astype(np.float64)
    gains: list[FloatArray] = []
    covs: list[FloatArray] = [p]
    for k in range(_MAX_TRANSIENT):
        g = p[:, 0] / (p[0, 0] + block.r)
        gains.append(g)
        p = a @ (p - np.outer(g, p[0, :])) @ a.T + q
        covs.append(p)
        if k > 0 and np.all(np.abs(gains[k] - gains[k - 1]) <= 1e-14 * np.abs(gains[k])):
            break
    covs[-1] = _riccati_fixed_point(block)
    table, cov_table = np.array(gains), np.array(covs)
    table.setflags(write=False)
    cov_table.setflags(write=False)
    return table, cov_table


def _filter_valid(
    block: CvBlock, yv: FloatArray, state: CvState, out: FloatArray | None = None
) -> tuple[FloatArray, CvState]:
    """The filter over measurements that all exist: x̂ (n, 2) and the state after them.

    With ``out`` (a (2, n) array) the states are written there as rows instead.
    """
    n = yv.size
    rows = np.empty((2, n)) if out is None else out
    if n == 0:
        return rows.T, state.copy()
    count = state.count
    table, covs = gain_table(block)
    m_transient = max(min(table.shape[0] - count, n), 0)
    steady_gain = table[-1]
    p_end = covs[min(count + n, covs.shape[0] - 1)].copy()
    # x_prev with A x_prev = x_pred: both parts continue the recursion x_k = M_k x_{k-1} + g_k y_k.
    t = block.sample_time_s
    x_prev = np.array([state.x_pred[0] - t * state.x_pred[1], state.x_pred[1]])
    if m_transient:
        plan = _transient_plan(block, count, m_transient)
        rows[:, :m_transient] = _transient_filter(plan, x_prev, yv[:m_transient])
        x_prev = rows[:, m_transient - 1].copy()
    if m_transient < n:
        _steady_filter(block, steady_gain, x_prev, yv[m_transient:], rows[:, m_transient:])
    new_count = count + n
    x_last = rows[:, -1]
    x_pred = np.array([x_last[0] + t * x_last[1], x_last[1]])
    return rows.T, CvState(x_pred, p_end, new_count)


@lru_cache(maxsize=32)
def _riccati_fixed_point(block: CvBlock) -> FloatArray:
    """The steady predicted covariance of the block (fixed point of the Riccati recursion)."""
    p = np.diag(block.p0).astype(np.float64)
    a = block.a
    q = np.diag(block.q)
    g = np.zeros(2)
    for _ in range(200_000):
        g_new = p[:, 0] / (p[0, 0] + block.r)
        p = a @ (p - np.outer(g_new, p[0, :])) @ a.T + q
        if np.all(np.abs(g_new - g) <= 1e-14 * np.abs(g_new)):
            break
        g = g_new
    p.setflags(write=False)
    return p


@dataclass(frozen=True)
class _ScanPlan:
    """The data-independent half of the transient scan: gains and per-pass matrices."""

    gains: FloatArray  # (2, m): g_k
    first: FloatArray  # (2, 2): M_1, which maps the state before the first measurement
    passes: tuple[tuple[int, FloatArray], ...]  # (shift s, (2, 2, m − s) products for k ≥ s)


def _scan_plan(sample_time_s: float, gains: FloatArray) -> _ScanPlan:
    """Matrices M_k = (I − g_k c) A and their products for each pass of the prefix scan."""
    t = sample_time_s
    m = gains.shape[0]
    g0, g1 = gains[:, 0], gains[:, 1]
    # M_k = [[1 − g0, T(1 − g0)], [−g1, 1 − g1 T]], stacked as (2, 2, m)
    mats = np.stack([np.stack([1.0 - g0, t * (1.0 - g0)]), np.stack([-g1, 1.0 - g1 * t])])
    first = mats[:, :, 0].copy()
    passes: list[tuple[int, FloatArray]] = []
    shift = 1
    while shift < m:
        a = mats[:, :, shift:].copy()
        passes.append((shift, a))
        if 2 * shift < m:
            # M_k ← M_k M_{k−s} for k ≥ s (the composition over 2s steps)
            p = mats[:, :, :-shift]
            prod = np.einsum("ijk,jlk->ilk", a, p)
            mats = np.concatenate([mats[:, :, :shift], prod], axis=2)
        shift *= 2
    return _ScanPlan(gains=np.ascontiguousarray(gains.T), first=first, passes=tuple(passes))


@lru_cache(maxsize=64)
def _transient_plan(block: CvBlock, start: int, length: int) -> _ScanPlan:
    """The scan plan of gains start … start + length − 1 of the block's gain table."""
    table, _ = gain_table(block)
    return _scan_plan(block.sample_time_s, table[start : start + length])


def _transient_filter(plan: _ScanPlan, x_prev: FloatArray, y: FloatArray) -> FloatArray:
    """x_k = M_k x_{k-1} + g_k y_k with time-varying M_k = (I − g_k c) A, as a parallel scan.

    The composition of the affine maps x ↦ M x + b is associative, so the recursion over the
    m transient samples is an inclusive prefix scan in log2(m) array passes (Hillis–Steele)
    instead of m Python steps; it only sums the same products in another order.
    """
    b = plan.gains * y
    b[:, 0] += plan.first @ x_prev
    for shift, a in plan.passes:
        q = b[:, :-shift]
        # b_k ← M_k b_{k−s} + b_k for k ≥ s, from the previous pass (q is read before b moves).
        b[:, shift:] += a[:, 0] * q[0] + a[:, 1] * q[1]
    return b


@lru_cache(maxsize=64)
def _steady_iir(
    block: CvBlock, gain: tuple[float, float]
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """M = (I − g c) A of the steady gain and the transfer functions y → x̂ of both states.

    Returns M, the denominator [1, −tr M, det M] and the numerators [g_i, n_i] of the two
    outputs: (I − M z⁻¹)⁻¹ g = adj(zI − M) g z / det(zI − M).
    """
    g = np.array(gain)
    m = (np.eye(2) - np.outer(g, np.array([1.0, 0.0]))) @ block.a
    den = np.array([1.0, -(m[0, 0] + m[1, 1]), m[0, 0] * m[1, 1] - m[0, 1] * m[1, 0]])
    num0 = np.array([g[0], m[0, 1] * g[1] - m[1, 1] * g[0]])
    num1 = np.array([g[1], m[1, 0] * g[0] - m[0, 0] * g[1]])
    return m, den, num0, num1


def _steady_filter(
    block: CvBlock, gain: FloatArray, x_prev: FloatArray, y: FloatArray, out: FloatArray
) -> None:
    """x_k = M x_{k-1} + g y_k with M = (I − g c) A, continuing from x_prev, into ``out``.

    Each state is y through a second-order IIR (one :func:`scipy.signal.lfilter` call);
    the initial conditions of its transposed direct form carry the free response M^k x_prev:
    zi = [(M x_prev)_i, −det M · x_prev_i]. ``out`` is (2, n): one row per state.
    """
    m, den, num0, num1 = _steady_iir(block, (float(gain[0]), float(gain[1])))
    free = m @ x_prev
    for i, num in enumerate((num0, num1)):
        zi = np.array([free[i], -den[2] * x_prev[i]])
        out[i], _ = lfilter(num, den, y, zi=zi)


def kalman_filter_batch(
    settings: KalmanSettings,
    y: FloatArray,
    states: tuple[CvState, CvState] | None = None,
) -> tuple[FloatArray, tuple[CvState, CvState]]:
    """Batch 4-state filter: y (n, 2) = [κ, F_nom] → x̂ (n, 4); equal to :class:`KalmanFilter`.

    A sample with any NaN measurement pauses both blocks (they share their inputs' validity).
    """
    y = np.asarray(y, dtype=np.float64)
    rows, new_states = kalman_filter_pair(settings, y[:, 0], y[:, 1], states)
    return rows.T, new_states


def kalman_filter_pair(
    settings: KalmanSettings,
    kappa: FloatArray,
    force: FloatArray,
    states: tuple[CvState, CvState] | None = None,
) -> tuple[FloatArray, tuple[CvState, CvState]]:
    """:func:`kalman_filter_batch` on two separate sequences, the result as rows.

    Parameters
    ----------
    settings
        The filter.
    kappa, force
        Measurements κ [1/m] and F_nom [N], shape (n,); a NaN in either pauses both blocks.
    states
        Predicted states to start from (default: x0, P0).

    Returns
    -------
    x
        Rows [κ̂, κ̂̇, F̂_nom, F̂̇_nom], shape (4, n) [1/m, 1/(m·s), N, N/s]; NaN where paused.
    states
        The predicted states after the last measurement.
    """
    kappa = np.asarray(kappa, dtype=np.float64)
    force = np.asarray(force, dtype=np.float64)
    n = kappa.size
    valid = np.isfinite(kappa) & np.isfinite(force)
    starts = states or initial_states(settings)
    if bool(valid.all()):
        x = np.empty((4, n))
        _, st0 = _filter_valid(settings.block(0), kappa, starts[0], x[0:2])
        _, st1 = _filter_valid(settings.block(1), force, starts[1], x[2:4])
        return x, (st0, st1)
    idx = np.flatnonzero(valid)
    rows = np.empty((4, idx.size))
    _, st0 = _filter_valid(settings.block(0), kappa[idx], starts[0], rows[0:2])
    _, st1 = _filter_valid(settings.block(1), force[idx], starts[1], rows[2:4])
    x = np.full((4, n), np.nan)
    for r in range(4):
        x[r, idx] = rows[r]
    return x, (st0, st1)


def initial_states(settings: KalmanSettings) -> tuple[CvState, CvState]:
    """Both blocks at x0, P0."""
    return cv_initial_state(settings.block(0)), cv_initial_state(settings.block(1))
