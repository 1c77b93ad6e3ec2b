"""Scoring a simulated impact peak against the experiment's own scatter, and an ensemble against it.

An impact register (:mod:`workbench.experiment.register`) holds the peaks of one impact over many
repetitions of the same experiment. A deterministic run gives one peak; it is placed in that
empirical distribution, never against a mean +- 2 std band (the distributions are skewed to the
right: SPHERIC Test 10's impact 3 would get a band reaching below every measured value):

- **percentile**: the share of repetitions strictly below the simulated peak, in %;
- **band**: the central 95 % of the register, its empirical 2.5 and 97.5 % points (linear
  interpolation between order statistics, numpy's default); ``inside`` when band_lo <= peak <= band_hi;
- **IQR distance**: (peak - median) / (q75 - q25), a robust z-score (0 at the median, +-0.5 at the
  quartiles).

An ensemble of N members of one solver (:mod:`workbench.solvers.perturbation`) gives a sample of
the solver's own peaks. Per impact:

- its spread: median, min-max, and the empirical 2.5-97.5 % interval when N >= ``MIN_FOR_INTERVAL``;
- a two-sample comparison with the register: the Mann-Whitney U test (two-sided, scipy.stats;
  exact for small samples without ties) and the ratio of medians (members / register) with a
  percentile-bootstrap 95 % interval (both samples resampled independently, ``BOOTSTRAP`` draws,
  a fixed seed so a report is reproducible). With a handful of members the test has little power
  (it sees only shifts of the order of the register's own spread) and the bootstrap interval of a
  median of 5 values is wide and coarse; the report states N beside every figure and says so.
- the run-to-run standard uncertainty of the peak: the members' sample standard deviation (ddof 1),
  the part of u_num that a grid study does not see (:mod:`.validation_uncertainty`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

#: the central band of a register, in %
BAND = (2.5, 97.5)
#: an ensemble's own 95 % interval is shown from this many members on
MIN_FOR_INTERVAL = 20
BOOTSTRAP = 10_000
BOOTSTRAP_SEED = 20140801


def percentile_in(values: np.ndarray, x: float) -> float:
    """The share of ``values`` strictly below ``x``, in %."""
    values = np.asarray(values, dtype=float)
    return 100.0 * float(np.count_nonzero(values < x)) / len(values)


def register_statistics(values: np.ndarray) -> dict[str, float]:
    """n, median, quartiles, central band and range of a register's values (Pa)."""
    v = np.asarray(values, dtype=float)
    lo, q1, med, q3, hi = np.percentile(v, [BAND[0], 25.0, 50.0, 75.0, BAND[1]])
    return {"n": int(len(v)), "median": float(med), "q25": float(q1), "q75": float(q3), "iqr": float(q3 - q1),
            "band_lo": float(lo), "band_hi": float(hi), "min": float(v.min()), "max": float(v.max()),
            "mean": float(v.mean()), "std": float(v.std(ddof=1)) if len(v) > 1 else math.nan}


def score_peak(values: np.ndarray, peak: float) -> dict[str, Any]:
    """Where a simulated peak falls in a register: percentile, inside the band, IQR distance."""
    stats = register_statistics(values)
    iqr = stats["iqr"]
    return {"peak": float(peak), "percentile": percentile_in(values, peak),
            "inside_band": bool(stats["band_lo"] <= peak <= stats["band_hi"]),
            "iqr_distance": float((peak - stats["median"]) / iqr) if iqr > 0 else math.nan,
            "register": stats}


def ensemble_spread(members: np.ndarray) -> dict[str, Any]:
    """Median, min, max (and the 95 % interval from MIN_FOR_INTERVAL members) of an ensemble's peaks."""
    m = np.asarray(members, dtype=float)
    m = m[np.isfinite(m)]
    out: dict[str, Any] = {"n": int(len(m))}
    if not len(m):
        return out
    out.update(median=float(np.median(m)), min=float(m.min()), max=float(m.max()),
               std=float(m.std(ddof=1)) if len(m) > 1 else None,
               relative_spread=float((m.max() - m.min()) / np.median(m)) if np.median(m) else None)
    if len(m) >= MIN_FOR_INTERVAL:
        lo, hi = np.percentile(m, BAND)
        out.update(interval_lo=float(lo), interval_hi=float(hi))
    return out


def compare_samples(members: np.ndarray, register: np.ndarray, draws: int = BOOTSTRAP,
                    seed: int = BOOTSTRAP_SEED) -> dict[str, Any]:
    """Mann-Whitney U (two-sided) of members against the register, and the ratio of their medians with
    a percentile-bootstrap 95 % interval."""
    from scipy import stats

    m = np.asarray(members, dtype=float)
    m = m[np.isfinite(m)]
    r = np.asarray(register, dtype=float)
    out: dict[str, Any] = {"n_members": int(len(m)), "n_register": int(len(r))}
    if len(m) < 2 or len(r) < 2:
        return out
    test = stats.mannwhitneyu(m, r, alternative="two-sided")
    out["mann_whitney_u"] = float(test.statistic)
    out["mann_whitney_p"] = float(test.pvalue)
    rng = np.random.default_rng(seed)
    med_m = np.median(m[rng.integers(0, len(m), size=(draws, len(m)))], axis=1)
    med_r = np.median(r[rng.integers(0, len(r), size=(draws, len(r)))], axis=1)
    ratio = med_m / med_r
    lo, hi = np.percentile(ratio, BAND)
    out.update(median_ratio=float(np.median(m) / np.median(r)), median_ratio_lo=float(lo), median_ratio_hi=float(hi))
    return out


def band_count(rows: list[dict[str, Any]]) -> tuple[int, int]:
    """(impacts inside the band, impacts scored) of a solver's register rows."""
    scored = [r for r in rows if r.get("inside_band") is not None]
    return sum(1 for r in scored if r["inside_band"]), len(scored)
