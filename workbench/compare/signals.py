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


def high_frequency_share(t: np.ndarray, p: np.ndarray, cutoff_hz: float = 50.0) -> float:
    """Share of the signal's fluctuation energy above ``cutoff_hz`` (0..1), uniform sampling assumed.

    The index behind the paper's observation that the traditional MPS pressure carries 'strong
    oscillations with high frequency' (Sec. 2.2): sum |P(f)|^2 over f > cutoff divided by the sum over
    f > 0, with P the FFT of p minus its mean.
    """
    t = np.asarray(t, dtype=float)
    p = np.asarray(p, dtype=float)
    dt = float(np.median(np.diff(t)))
    spec = np.abs(np.fft.rfft(p - p.mean())) ** 2
    freq = np.fft.rfftfreq(len(p), dt)
    total = spec[freq > 0].sum()
    return float(spec[freq > cutoff_hz].sum() / total) if total > 0 else 0.0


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
