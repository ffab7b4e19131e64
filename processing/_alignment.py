"""Time alignment: device clocks onto the host time base, rates, clean-up and resampling.

Every sensor stamps its frames with its own clock (``device_time_ns``); the recorder
stamps their arrival (``host_time_ns``). Arrival = capture + a positive, varying latency,
so the host-versus-device points lie *above* a line whose slope is the clock rate ratio
(drift) and whose intercept is the clock offset plus the smallest latency. The fit below
estimates that lower envelope robustly; a calibration clock offset (Leap device clock +
offset = Kinect device clock) then pins the Leap clock to the Kinect's, which removes the
difference between the two sensors' smallest latencies that no host-only fit can see.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ._errors import ProcessingError

__all__ = [
    "ClockFit",
    "TimeStampReport",
    "check_time_stamps",
    "estimate_lag_ns",
    "fit_clock",
    "leap_clock_from_offset",
    "measure_rate_hz",
    "output_times_ns",
    "resample_linear",
]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]


@dataclass(frozen=True, slots=True)
class TimeStampReport:
    """What :func:`check_time_stamps` dropped from one stream.

    Attributes
    ----------
    stream : str
    keep : ndarray of shape (n,), bool
        Frames kept (strictly increasing device time).
    n_duplicates : int
        Frames whose device time equals an earlier frame's.
    n_out_of_order : int
        Frames whose device time is earlier than an earlier frame's.
    """

    stream: str
    keep: BoolArray
    n_duplicates: int
    n_out_of_order: int

    @property
    def n_dropped(self) -> int:
        """Frames dropped in total."""
        return self.n_duplicates + self.n_out_of_order


def check_time_stamps(device_time_ns: IntArray, *, stream: str) -> TimeStampReport:
    """Keep the frames whose device time is later than every frame before them.

    Duplicated stamps (a frame delivered twice) and stamps that go back in time (a frame
    arriving out of order, a clock reset) are dropped; the first occurrence is kept.

    Parameters
    ----------
    device_time_ns : ndarray of shape (n,), int64
    stream : str
        Stream name used in the report.

    Returns
    -------
    TimeStampReport

    Examples
    --------
    >>> import numpy as np
    >>> r = check_time_stamps(np.array([0, 10, 10, 5, 20]), stream="kinect")
    >>> r.keep.tolist(), r.n_duplicates, r.n_out_of_order
    ([True, True, False, False, True], 1, 1)
    """
    t = np.asarray(device_time_ns, dtype=np.int64)
    if t.size == 0:
        return TimeStampReport(stream, np.zeros(0, bool), 0, 0)
    previous_max = np.concatenate([[np.iinfo(np.int64).min], np.maximum.accumulate(t)[:-1]])
    keep = t > previous_max
    duplicate = ~keep & (t == previous_max)
    n_dup = int(np.count_nonzero(duplicate))
    return TimeStampReport(stream, keep, n_dup, int(np.count_nonzero(~keep)) - n_dup)


def measure_rate_hz(times_ns: IntArray) -> float:
    """Sample rate from time stamps: 1 / median interval (NaN with fewer than 2 stamps).

    Examples
    --------
    >>> import numpy as np
    >>> round(measure_rate_hz(np.arange(0, 10**9, 33_333_333)), 3)
    30.0
    """
    t = np.asarray(times_ns, dtype=np.int64)
    if t.size < 2:
        return float("nan")
    dt = np.diff(t)
    dt = dt[dt > 0]
    return float(1e9 / np.median(dt)) if dt.size else float("nan")


@dataclass(frozen=True, slots=True)
class ClockFit:
    """A linear map from a device clock to the host clock.

    ``host = host_ref_ns + offset_ns + rate · (device − device_ref_ns)``.

    Attributes
    ----------
    device_ref_ns, host_ref_ns : int
        Reference stamps (the stream's first frame) that keep the arithmetic exact.
    offset_ns : float
        Host time of ``device_ref_ns`` minus ``host_ref_ns``.
    rate : float
        Host nanoseconds per device nanosecond (1 + drift).
    latency_p50_ns, latency_p95_ns : float
        Median and 95th percentile of the arrival latency above the fitted line.
    n_used : int
        Frames the fit used.
    method : str
        ``"lower_envelope"``, ``"device_clock"`` (no host times: device clock only) or
        ``"pinned"`` (offset from a calibration clock offset).
    """

    device_ref_ns: int
    host_ref_ns: int
    offset_ns: float
    rate: float
    latency_p50_ns: float
    latency_p95_ns: float
    n_used: int
    method: str

    @property
    def drift_ppm(self) -> float:
        """Rate error of the device clock in parts per million."""
        return (self.rate - 1.0) * 1e6

    def host_from_device(self, device_ns: IntArray) -> IntArray:
        """Host time (int64 ns) of device stamps."""
        d = (np.asarray(device_ns, dtype=np.int64) - self.device_ref_ns).astype(np.float64)
        return self.host_ref_ns + np.round(self.offset_ns + self.rate * d).astype(np.int64)


def fit_clock(
    device_ns: IntArray, host_ns: IntArray | None, *, n_windows: int = 32, stream: str = ""
) -> ClockFit:
    """Fit the lower envelope of host arrival times against device times.

    The session is cut into ``n_windows`` windows of equal device time; the frame with the
    smallest latency (relative to a least-squares line) of each window is a point of the
    envelope. The rate is the Theil–Sen slope (median of pairwise slopes) of those points
    and the offset their median intercept, so a few late or early arrivals cannot tilt it.

    Parameters
    ----------
    device_ns : ndarray of shape (n,), int64
        Device stamps, strictly increasing (see :func:`check_time_stamps`).
    host_ns : ndarray of shape (n,), int64, or None
        Arrival stamps. ``None`` (or all equal) means the recording has no host time:
        the device clock itself becomes the time base (rate 1, offset 0).
    n_windows : int
    stream : str
        Name for error messages.

    Returns
    -------
    ClockFit

    Raises
    ------
    ProcessingError
        If the stream is empty.
    """
    device = np.asarray(device_ns, dtype=np.int64)
    if device.size == 0:
        raise ProcessingError(f"stream '{stream}': no frames to fit a clock to", stream=stream)
    d_ref = int(device[0])
    if host_ns is None or np.ptp(np.asarray(host_ns, dtype=np.int64)) == 0 or device.size < 4:
        if host_ns is None or device.size == 0:
            h_ref = d_ref
        else:
            h_ref = int(np.min(np.asarray(host_ns, np.int64) - (device - d_ref)))
        return ClockFit(d_ref, h_ref, 0.0, 1.0, 0.0, 0.0, int(device.size), "device_clock")
    host = np.asarray(host_ns, dtype=np.int64)
    h_ref = int(host[0])
    x = (device - d_ref).astype(np.float64)
    y = (host - h_ref).astype(np.float64)
    # first guess: least squares, then the per-window minima of the residuals
    if np.ptp(x) > 0:  # the least-squares line in closed form (np.polyfit's lstsq: slower)
        mx, my = float(np.mean(x)), float(np.mean(y))
        xc = x - mx
        slope0 = float(np.sum(xc * (y - my)) / np.sum(xc * xc))  # not BLAS: no threads
        icpt0 = my - slope0 * mx
    else:
        slope0, icpt0 = 1.0, float(np.mean(y - x))
    resid = y - (icpt0 + slope0 * x)
    k = int(min(n_windows, max(2, device.size // 8)))
    edges = np.linspace(x[0], x[-1], k + 1)
    # window w holds edges[w] <= x < edges[w + 1] (the last one up to x[-1]); x increases,
    # so each is a contiguous run: its bounds from k - 1 searches of x, not n of the edges
    bounds = np.concatenate([[0], np.searchsorted(x, edges[1:k], side="left"), [x.size]])
    # the first frame of least residual in each window that has frames
    runs = zip(bounds[:-1], bounds[1:], strict=True)
    env = np.array([lo + int(np.argmin(resid[lo:hi])) for lo, hi in runs if hi > lo], np.int64)
    ex, ey = x[env], y[env]
    if env.size >= 2:
        i, j = np.triu_indices(env.size, 1)
        dx = ex[j] - ex[i]
        ok = dx > 0
        slope = float(np.median((ey[j] - ey[i])[ok] / dx[ok])) if np.any(ok) else float(slope0)
    else:
        slope = float(slope0)
    offset = float(np.median(ey - slope * ex))
    latency = y - (offset + slope * x)
    # the envelope median sits a little above the true minimum: move it onto the lowest
    # few percent so that "latency" is >= 0 for nearly every frame (one selection for the
    # three quantiles: three took 2.5 ms of the Leap's 3.7 ms on a 10-minute session)
    floor, median, p95 = (float(v) for v in np.percentile(latency, [1.0, 50.0, 95.0]))
    offset += floor
    return ClockFit(
        d_ref,
        h_ref,
        offset,
        slope,
        median - floor,
        p95 - floor,
        int(device.size),
        "lower_envelope",
    )


def leap_clock_from_offset(
    leap_fit: ClockFit, kinect_fit: ClockFit, clock_offset_ns: int
) -> ClockFit:
    """Pin the Leap clock to the Kinect clock through a calibration clock offset.

    Parameters
    ----------
    leap_fit, kinect_fit : ClockFit
        The two streams' own fits; the Leap keeps its rate (drift).
    clock_offset_ns : int
        Leap device time + ``clock_offset_ns`` = Kinect device time, at the Leap's first
        frame (``leap_fit.device_ref_ns``).

    Returns
    -------
    ClockFit
        Maps Leap device stamps onto the host time base of the Kinect fit.
    """
    kinect_device = np.array([leap_fit.device_ref_ns + int(clock_offset_ns)], dtype=np.int64)
    host = int(kinect_fit.host_from_device(kinect_device)[0])
    return ClockFit(
        leap_fit.device_ref_ns,
        host,
        0.0,
        leap_fit.rate,
        leap_fit.latency_p50_ns,
        leap_fit.latency_p95_ns,
        leap_fit.n_used,
        "pinned",
    )


def output_times_ns(kinect_times_ns: IntArray, *, resample: str, output_rate_hz: float) -> IntArray:
    """The output time grid: the Kinect frame times, or a fixed rate over their span.

    Parameters
    ----------
    kinect_times_ns : ndarray of shape (n,), int64
        Kinect frames on the common (host) time base.
    resample : {"kinect", "fixed"}
    output_rate_hz : float
        Rate of the fixed grid.
    """
    t = np.asarray(kinect_times_ns, dtype=np.int64)
    if resample == "kinect" or t.size < 2:
        return t.copy()
    if resample != "fixed":
        raise ValueError(f"resample: expected 'kinect' or 'fixed', got {resample!r}")
    step = 1e9 / output_rate_hz
    n = int(np.floor((t[-1] - t[0]) / step)) + 1
    grid: IntArray = t[0] + np.round(np.arange(n) * step).astype(np.int64)
    return grid


def resample_linear(
    t_src_ns: IntArray,
    values: FloatArray,
    t_dst_ns: IntArray,
    *,
    max_gap_s: float,
    exact_tol_ns: int = 0,
) -> tuple[FloatArray, BoolArray]:
    """Linear interpolation of points onto new times, only across short gaps.

    A destination time gets a value if it lies between two valid source samples at most
    ``max_gap_s`` apart (or within ``exact_tol_ns`` of one); otherwise NaN.

    Parameters
    ----------
    t_src_ns : ndarray of shape (n,), int64
        Increasing source times.
    values : ndarray of shape (n, k, 3) or (n, 3)
        Points; a point is valid where all its coordinates are finite.
    t_dst_ns : ndarray of shape (m,), int64
    max_gap_s : float
    exact_tol_ns : int
        Destination times this close to a valid source sample take its value and are
        not flagged as interpolated.

    Returns
    -------
    out : ndarray of shape (m, k, 3) or (m, 3)
        NaN where not bridged.
    interpolated : ndarray of shape (m, k) or (m,), bool
        True where the value was interpolated between two samples.

    Examples
    --------
    >>> import numpy as np
    >>> v = np.array([[0.0, 0, 0], [np.nan] * 3, [2.0, 0, 0]])
    >>> out, interp = resample_linear(np.array([0, 10, 20]), v, np.array([5, 20]),
    ...                               max_gap_s=1.0)
    >>> out[:, 0].tolist(), interp.tolist()
    ([0.5, 2.0], [True, False])
    """
    vals = np.asarray(values, dtype=np.float64)
    single = vals.ndim == 2
    if single:
        vals = vals[:, None, :]
    t_src = np.asarray(t_src_ns, dtype=np.int64)
    t_dst = np.asarray(t_dst_ns, dtype=np.int64)
    n_dst, k = t_dst.size, vals.shape[1]
    out = np.full((n_dst, k, 3), np.nan)
    interp = np.zeros((n_dst, k), dtype=bool)
    valid = np.all(np.isfinite(vals), axis=-1)
    max_gap_ns = max_gap_s * 1e9
    # points sharing a validity mask are interpolated together
    masks, group = np.unique(valid, axis=1, return_inverse=True)
    group = np.asarray(group).reshape(-1)
    for g in range(masks.shape[1]):
        cols = np.flatnonzero(group == g)
        idx = np.flatnonzero(masks[:, g])
        if idx.size == 0:
            continue
        ts = t_src[idx]
        right = np.searchsorted(ts, t_dst, side="left")
        hi = np.clip(right, 0, idx.size - 1)
        lo = np.clip(right - 1, 0, idx.size - 1)
        d_hi = ts[hi] - t_dst
        d_lo = t_dst - ts[lo]
        exact_hi = np.abs(d_hi) <= exact_tol_ns
        exact_lo = np.abs(d_lo) <= exact_tol_ns
        inside = (right > 0) & (right < idx.size) & ((ts[hi] - ts[lo]) <= max_gap_ns)
        span = (ts[hi] - ts[lo]).astype(np.float64)
        with np.errstate(invalid="ignore", divide="ignore"):
            w = np.where(span > 0, (t_dst - ts[lo]) / span, 0.0)
        v_lo = vals[idx[lo]][:, cols]
        v_hi = vals[idx[hi]][:, cols]
        est = v_lo + w[:, None, None] * (v_hi - v_lo)
        exact = exact_hi | exact_lo
        est = np.where(exact_hi[:, None, None], v_hi, np.where(exact_lo[:, None, None], v_lo, est))
        ok = inside | exact
        out[:, cols] = np.where(ok[:, None, None], est, np.nan)
        interp[:, cols] = (inside & ~exact)[:, None]
    if single:
        return out[:, 0], interp[:, 0]
    return out, interp


def estimate_lag_ns(
    t_ref_ns: IntArray,
    ref_m: FloatArray,
    t_other_ns: IntArray,
    other_m: FloatArray,
    *,
    max_lag_s: float = 0.15,
    max_gap_s: float = 0.1,
    max_samples: int = 3000,
    min_rise: float = 0.01,
) -> tuple[int, float]:
    """Time lag of one stream against another measuring the same points.

    Finds δ minimising the mean squared difference between ``ref(t)`` and
    ``other(t + δ)`` summed over the points, after removing each point's mean offset (so
    a small calibration bias does not matter): the other stream's stamps are late by δ,
    and ``t_other − δ`` aligns it. The search is a coarse-to-fine grid (5 ms, 0.5 ms,
    0.05 ms). Use a smoothed reference: raw Kinect noise swamps the cost differences.

    Parameters
    ----------
    t_ref_ns : ndarray of shape (n,), int64
    ref_m : ndarray of shape (n, k, 3)
        NaN where missing.
    t_other_ns : ndarray of shape (m,), int64
    other_m : ndarray of shape (m, k, 3)
    max_lag_s : float
        Search range ±.
    max_gap_s : float
        The other stream is interpolated only across gaps this short.
    max_samples : int
        Only the ``max_samples`` reference samples around the most motion are used.
    min_rise : float
        The data must determine the lag: at 45 ms or more from it, on both sides and
        inside the search range, the cost must be at least ``1 + min_rise`` times its
        minimum. Else the lag is not told (a 5 s synthetic session, one reach of 10 cm and
        a noisy Kinect hand: a cost that falls by 9 % over ±150 ms without a minimum inside,
        its least value 149 ms from the truth). So a lag within 45 ms of ±``max_lag_s``
        is not told either: widen the range.

    Returns
    -------
    lag_ns : int
        0 when there is too little overlap or the data do not determine the lag.
    rms_m : float
        Residual RMS per point at the best lag (NaN in those cases).
    """
    ref = np.asarray(ref_m, float)
    t_ref = np.asarray(t_ref_ns, np.int64)
    other = np.asarray(other_m, float)
    t_oth = np.asarray(t_other_ns, np.int64)
    if ref.ndim == 2:
        ref, other = ref[:, None], other[:, None]
    if t_ref.size > max_samples:
        # the window of max_samples frames with the most motion
        step = np.nan_to_num(np.linalg.norm(np.diff(ref, axis=0), axis=-1), nan=0.0).sum(1)
        c = np.concatenate([[0.0], np.cumsum(step)])
        w = c[max_samples - 1 :] - c[: c.size - max_samples + 1]
        a = int(np.argmax(w))
        t_ref, ref = t_ref[a : a + max_samples], ref[a : a + max_samples]
    base = t_oth[0] if t_oth.size else 0
    tracks = []
    for i in range(ref.shape[1]):
        ok_o = np.all(np.isfinite(other[:, i]), axis=1)
        ok_r = np.all(np.isfinite(ref[:, i]), axis=1)
        if np.count_nonzero(ok_o) >= 20 and np.count_nonzero(ok_r) >= 20:
            to = (t_oth[ok_o] - base).astype(np.float64)
            tracks.append(
                (to, other[ok_o, i], (t_ref[ok_r] - base).astype(np.float64), ref[ok_r, i])
            )
    if not tracks:
        return 0, float("nan")
    max_gap_ns = max_gap_s * 1e9
    grid = ((5e6, max_lag_s * 1e9), (5e5, 6e6), (5e4, 6e5))  # coarse to fine: step, half range
    reach_ns = sum(half for _, half in grid)  # how far the search can go

    def covered(to: FloatArray, t: FloatArray) -> BoolArray:
        """Whether the other stream can be interpolated at ``t``: inside it, not in a gap."""
        j = np.searchsorted(to, t)
        jj = np.clip(j, 1, to.size - 1)
        ok: BoolArray = (j > 0) & (j < to.size) & ((to[jj] - to[jj - 1]) <= max_gap_ns)
        return ok

    # Every lag is scored on the same reference samples: those the other stream covers at
    # every lag the search can reach. Else samples come and go with the lag, and one at
    # the edge of the data with a large error (the smoother's last frames, mid-motion)
    # moves the cost by more than the lag does (a 5 s synthetic session: 134 ms found
    # against -12 ms).
    lags = np.arange(-reach_ns, reach_ns + 2.5e6, 2.5e6)  # steps under a Leap frame
    common = []
    for to, po, tr, pr in tracks:
        keep = np.ones(tr.size, bool)
        for lag in lags:
            keep &= covered(to, tr + lag)
        common.append((to, po, tr[keep], pr[keep]))

    def cost(lag_ns: float) -> float:
        total, count = 0.0, 0
        for to, po, tr, pr in common:
            if tr.size < 20:
                return float("inf")
            t = tr + lag_ns
            o = np.column_stack([np.interp(t, to, po[:, c]) for c in range(3)])
            diff = pr - o
            diff -= diff.mean(axis=0)
            total += float(np.mean(np.sum(diff**2, axis=1)))
            count += 1
        return total / count

    best = 0.0
    for step_ns, half_ns in grid:
        lags = best + np.arange(-half_ns, half_ns + step_ns / 2, step_ns)
        costs = np.array([cost(lag) for lag in lags])
        if not np.any(np.isfinite(costs)):
            return 0, float("nan")
        k = int(np.argmin(costs))
        if step_ns == grid[0][0] and not _clear_minimum(lags, costs, k, min_rise):
            return 0, float("nan")
        best = float(lags[k])
    return int(round(best)), float(np.sqrt(cost(best)))


#: How far from the lag the cost must have risen (:func:`estimate_lag_ns`'s ``min_rise``).
_RISE_AFTER_NS = 45e6


def _clear_minimum(lags: FloatArray, costs: FloatArray, best: int, min_rise: float) -> bool:
    """Whether the cost over the coarse lag grid rises by ``min_rise`` (relative) from its
    minimum at ``best`` on both sides, :data:`_RISE_AFTER_NS` or more away, inside the grid."""
    far = np.abs(lags - lags[best]) >= _RISE_AFTER_NS
    sides = (far & (lags < lags[best]), far & (lags > lags[best]))
    floor = (1.0 + min_rise) * costs[best]
    return all(bool(side.any()) and float(np.min(costs[side])) >= floor for side in sides)
