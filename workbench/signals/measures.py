"""Signal operations used to line runs up with each other and with experiment curves.

All functions take plain arrays (t in s, p in Pa) so that they work on any run or curve.
"""

from __future__ import annotations

import numpy as np
import pandas as pd


def window_extremes(t: np.ndarray, p: np.ndarray, width: float, t_first: float = 0.0) -> pd.DataFrame:
    """Min and max of p over windows (t_first + (k-1) w, t_first + k w], k = 1, 2, ...

    This is how the SPHERIC envelope was made from its 20 kHz record; applying it to a simulated
    series makes the two comparable sample for sample. Columns: t (window centre), p_min, p_max;
    windows without samples are dropped.
    """
    t = np.asarray(t, dtype=float)
    p = np.asarray(p, dtype=float)
    k = np.ceil((t - t_first) / width - 1e-9).astype(np.int64)
    keep = k >= 1
    df = pd.DataFrame({"k": k[keep], "p": p[keep]}).groupby("k")["p"].agg(["min", "max"])
    centre = t_first + (df.index.to_numpy() - 0.5) * width
    return pd.DataFrame({"t": centre, "p_min": df["min"].to_numpy(), "p_max": df["max"].to_numpy()})


def resample(t: np.ndarray, p: np.ndarray, t_new: np.ndarray) -> np.ndarray:
    """Linear interpolation of p(t) at t_new, NaN outside the span of t."""
    t = np.asarray(t, dtype=float)
    out = np.interp(t_new, t, np.asarray(p, dtype=float))
    out[(t_new < t[0] - 1e-12) | (t_new > t[-1] + 1e-12)] = np.nan
    return out


def best_lag(t_ref: np.ndarray, p_ref: np.ndarray, t: np.ndarray, p: np.ndarray, max_lag: float,
             dt: float | None = None) -> tuple[float, float]:
    """(lag, correlation): the time shift that best aligns p with p_ref (positive: p is late).

    Both series are resampled on a common uniform grid over their overlap; the lag maximises the
    Pearson correlation for shifts within +-max_lag.
    """
    t0, t1 = max(t_ref[0], t[0]), min(t_ref[-1], t[-1])
    if t1 - t0 <= 2 * max_lag:
        return float("nan"), float("nan")
    dt = dt or float(np.median(np.diff(t_ref)))
    grid = np.arange(t0, t1, dt)
    a = resample(t_ref, p_ref, grid)
    b = resample(t, p, grid)
    n_lag = int(round(max_lag / dt))
    best = (float("nan"), -np.inf)
    for k in range(-n_lag, n_lag + 1):
        # p is late by k*dt when b[i + k] matches a[i]
        if k >= 0:
            x, y = a[: len(a) - k], b[k:]
        else:
            x, y = a[-k:], b[: len(b) + k]
        if x.std() == 0 or y.std() == 0:
            continue
        c = float(np.corrcoef(x, y)[0, 1])
        if c > best[1]:
            best = (k * dt, c)
    return best


def high_frequency_share(t: np.ndarray, signals, cutoff_hz: float = 50.0) -> float:
    """Share of the fluctuation energy above ``cutoff_hz`` (0 = smooth, 1 = pure noise), pooled over
    one or more signals sampled at the times t (uniform sampling assumed).

    The index behind the paper's observation that the traditional MPS pressure carries 'strong
    oscillations with high frequency' (Sec. 2.2): the spectral energy above the cutoff, summed over
    the signals, divided by the energy at all non-zero frequencies. Pooling several probes makes it a steadier statistic than a
    single probe over a short window (at one probe over 1 s it moved between 0.1 and 0.7 with small
    changes of an MPS run's settings).

    Each signal has its mean removed and a Hann window applied, so that the record's ends do not leak
    energy to high frequencies (a slow drift becomes a smooth low-frequency bump under the window).
    """
    t = np.asarray(t, dtype=float)
    rows = np.atleast_2d(np.asarray(signals, dtype=float))
    if len(t) < 4:
        return float("nan")
    dt = float(np.median(np.diff(t)))
    freq = np.fft.rfftfreq(len(t), dt)
    window = np.hanning(len(t))
    high = total = 0.0
    for p in rows:
        p = p - p.mean()
        spec = np.abs(np.fft.rfft(p * window)) ** 2
        high += float(spec[freq > cutoff_hz].sum())
        total += float(spec[freq > 0].sum())
    return high / total if total > 0 else 0.0


def oscillation_period(t: np.ndarray, signal: np.ndarray, band: tuple[float, float] = (0.05, 5.0)) -> dict:
    """The period of a record's dominant (decaying) oscillation, e.g. free sloshing.

    The peak of the zero-padded Hann spectrum inside ``band`` (Hz) gives the first guess; a
    least-squares fit of exp(-d (t - t0)) (a sin(2 pi t / T) + b cos(2 pi t / T)) + c refines it over
    the whole record (a matched filter: broadband noise, e.g. particle noise in a wall pressure,
    averages out). A second oscillation of a higher frequency (a higher sloshing mode excited with
    the first: in a wall pressure it can hold a third of the variance) biases a one-mode fit by about
    1 % over three periods, so when the spectrum has a second peak above 1.3 times the first frequency
    with at least a tenth of its height, both are fitted together and the dominant one's period is
    returned. Returns ``period`` (s), ``decay`` (1/s), ``amplitude``, ``explained`` (the share of the
    record's variance the fit explains: a low value means there is no clean oscillation to measure)
    and ``components`` (1 or 2); period is NaN when the fit fails.
    """
    import warnings

    from scipy.optimize import OptimizeWarning, curve_fit

    t = np.asarray(t, dtype=float)
    x = np.asarray(signal, dtype=float)
    x = x - x.mean()
    n = len(x)
    nan = {"period": float("nan"), "decay": float("nan"), "amplitude": float("nan"), "explained": 0.0,
           "components": 0}
    if n < 16 or not np.any(x):
        return nan
    dt = float(np.median(np.diff(t)))
    spec = np.abs(np.fft.rfft(x * np.hanning(n), 16 * n))
    f = np.fft.rfftfreq(16 * n, dt)
    inside = (f > band[0]) & (f < band[1])
    if not inside.any():
        return nan
    f0 = float(f[inside][np.argmax(spec[inside])])

    def mode(tt, a, b, period, decay):
        phase = 2 * np.pi * tt / period
        return np.exp(-decay * (tt - tt[0])) * (a * np.sin(phase) + b * np.cos(phase))

    def one(tt, a, b, period, c, decay):
        return mode(tt, a, b, period, decay) + c

    def two(tt, a, b, period, decay, a2, b2, period2, decay2, c):
        return mode(tt, a, b, period, decay) + mode(tt, a2, b2, period2, decay2) + c

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", OptimizeWarning)
            popt, _ = curve_fit(one, t, x, p0=[x.std(), x.std(), 1.0 / f0, 0.0, 0.0], maxfev=20000)
    except (RuntimeError, ValueError):
        return nan
    explained = 1.0 - float((x - one(t, *popt)).var() / x.var())
    out = {"period": abs(float(popt[2])), "decay": float(popt[4]), "amplitude": float(np.hypot(popt[0], popt[1])),
           "explained": explained, "components": 1}
    higher = (f > 1.3 * f0) & (f < 4.0 * f0)
    if higher.any():
        k = np.flatnonzero(higher)
        j = k[np.argmax(spec[k])]
        if spec[j] >= 0.1 * spec[inside].max():
            f1 = float(f[j])
            try:
                with warnings.catch_warnings():  # the covariance is not used
                    warnings.simplefilter("ignore", OptimizeWarning)
                    p2, _ = curve_fit(two, t, x, p0=[popt[0], popt[1], popt[2], popt[4], 0.3 * x.std(),
                                                     0.3 * x.std(), 1.0 / f1, 0.0, popt[3]], maxfev=40000)
                explained2 = 1.0 - float((x - two(t, *p2)).var() / x.var())
                # the dominant component is the one that carries more of the record, whichever of the
                # two the fit converged to: started from the one-mode fit and the second peak, the
                # fit can hand the dominant oscillation to the second component and leave the first a
                # small growing remainder near f0 (a centre-of-mass record of a deep tank: 0.998 s
                # returned where both components' sum crosses zero every 0.46 s)
                first = mode(t, p2[0], p2[1], p2[2], p2[3]).std()
                second = mode(t, p2[4], p2[5], p2[6], p2[7]).std()
                a, b, period, decay = p2[0:4] if first >= second else p2[4:8]
                if explained2 > explained and abs(period * f0 - 1.0) < 0.3:
                    out = {"period": abs(float(period)), "decay": float(decay),
                           "amplitude": float(np.hypot(a, b)), "explained": explained2, "components": 2}
            except (RuntimeError, ValueError):
                pass
    return out


def error_norms(t_ref: np.ndarray, p_ref: np.ndarray, t: np.ndarray, p: np.ndarray) -> dict[str, float]:
    """RMS difference, RMS normalised by the reference range, and correlation over the overlap."""
    q = resample(t, p, t_ref)
    ok = np.isfinite(q) & np.isfinite(p_ref)
    if ok.sum() < 3:
        return {"rms_pa": float("nan"), "nrms": float("nan"), "correlation": float("nan")}
    d = q[ok] - p_ref[ok]
    rng = float(np.ptp(p_ref[ok])) or 1.0
    corr = float(np.corrcoef(q[ok], p_ref[ok])[0, 1]) if q[ok].std() > 0 and p_ref[ok].std() > 0 else float("nan")
    return {"rms_pa": float(np.sqrt(np.mean(d**2))), "nrms": float(np.sqrt(np.mean(d**2)) / rng),
            "correlation": corr}
