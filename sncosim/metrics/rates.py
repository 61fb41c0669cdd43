"""Event rates per 1,000 miles with exact Poisson (Garwood) confidence intervals, and Table I's
change rate (Vitelli et al. 2022, SafetyNet: "All metrics are reported as the total number of
events per 1000 miles"; Table I "Change Rate").

Pure functions over a pandas DataFrame of results rows, one row per episode, with columns
``planner`` (or whatever ``by`` names), ``miles`` and one bool column per event name (the rows
:func:`sncosim.metrics.score.score_episode` makes).

Confidence interval: the event count k over the total miles is treated as Poisson; the exact
(Garwood 1936) interval for its mean is ``[G^-1(alpha/2; k), G^-1(1 - alpha/2; k + 1)]`` where
``G^-1(p; a)`` is the quantile of a Gamma(shape a, scale 1) — the same as
``chi2.ppf(p, 2k) / 2`` and ``chi2.ppf(1 - p, 2k + 2) / 2``. scipy is not a dependency, so the
quantile is computed here by bisection on the regularized lower incomplete gamma function
(series / continued fraction with ``math.lgamma``, Numerical Recipes 6.2). Accuracy: the
incomplete gamma is evaluated to ~1e-14 relative; bisection runs to a relative width of 1e-12,
so bounds are exact to ~1e-10 relative (tests check them against the Poisson-sum identities and
tabulated values).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

import numpy as np
import pandas as pd

from sncosim.metrics.registry import EVENT_NAMES
from sncosim.paper import RATE_PER_MILES

CONFIDENCE = 0.95

_EPS = 1e-15
_MAX_ITER = 10_000


def gamma_p(a: float, x: float) -> float:
    """Regularized lower incomplete gamma P(a, x) for a > 0, x >= 0."""
    if a <= 0.0:
        raise ValueError("gamma_p needs a > 0")
    if x <= 0.0:
        return 0.0
    log_pre = -x + a * math.log(x) - math.lgamma(a)
    if x < a + 1.0:  # series
        term = total = 1.0 / a
        ap = a
        for _ in range(_MAX_ITER):
            ap += 1.0
            term *= x / ap
            total += term
            if abs(term) < abs(total) * _EPS:
                break
        return min(1.0, total * math.exp(log_pre))
    # continued fraction for Q(a, x) (modified Lentz)
    tiny = 1e-300
    b = x + 1.0 - a
    c = 1.0 / tiny
    d = 1.0 / b
    h = d
    for i in range(1, _MAX_ITER):
        an = -i * (i - a)
        b += 2.0
        d = an * d + b
        d = tiny if abs(d) < tiny else d
        c = b + an / c
        c = tiny if abs(c) < tiny else c
        d = 1.0 / d
        delta = d * c
        h *= delta
        if abs(delta - 1.0) < _EPS:
            break
    return max(0.0, 1.0 - math.exp(log_pre) * h)


def gamma_quantile(p: float, a: float) -> float:
    """x with P(a, x) = p (Gamma(shape a, scale 1) quantile), by bisection; 0 <= p < 1."""
    if not 0.0 <= p < 1.0:
        raise ValueError("gamma_quantile needs 0 <= p < 1")
    if p == 0.0:
        return 0.0
    lo, hi = 0.0, max(1.0, a)
    while gamma_p(a, hi) < p:
        lo, hi = hi, 2.0 * hi
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if gamma_p(a, mid) < p:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-12 * max(hi, 1e-300):
            break
    return 0.5 * (lo + hi)


def poisson_interval(k: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Exact (Garwood) two-sided interval for a Poisson mean after observing ``k`` events."""
    if k < 0:
        raise ValueError("k must be >= 0")
    alpha = 1.0 - confidence
    lower = 0.0 if k == 0 else gamma_quantile(alpha / 2.0, float(k))
    upper = gamma_quantile(1.0 - alpha / 2.0, float(k) + 1.0)
    return lower, upper


def event_rates(
    df: pd.DataFrame,
    by: Sequence[str] = ("planner",),
    events: Iterable[str] | None = None,
    per_miles: float = RATE_PER_MILES,
    confidence: float = CONFIDENCE,
) -> pd.DataFrame:
    """Events per ``per_miles`` miles for each group of ``by`` and each event (tidy, long format).

    ``events`` defaults to the EVENT_NAMES present as columns of ``df``; an event column counts a
    row as one event when truthy (NaN counts as no event). Returns one row per (group, event)
    with columns ``*by, event, count, miles, episodes, rate, ci_low, ci_high`` — rate and bounds
    in events per ``per_miles`` miles (NaN when the group drove 0 miles). ``by=()`` pools all
    rows. Pivot for a table: ``out.pivot(index="event", columns="planner", values="rate")``.
    """
    by = list(by)
    names = [e for e in EVENT_NAMES if e in df.columns] if events is None else list(events)
    groups = [((), df)] if not by else df.groupby(by, sort=True, dropna=False)
    rows = []
    for key, g in groups:
        key = key if isinstance(key, tuple) else (key,)
        miles = float(pd.to_numeric(g["miles"], errors="coerce").fillna(0.0).sum())
        for name in names:
            count = int(g[name].fillna(False).astype(bool).sum())
            lo, hi = poisson_interval(count, confidence)
            scale = per_miles / miles if miles > 0 else math.nan
            rows.append(
                {
                    **dict(zip(by, key)),
                    "event": name,
                    "count": count,
                    "miles": miles,
                    "episodes": len(g),
                    "rate": count * scale,
                    "ci_low": lo * scale,
                    "ci_high": hi * scale,
                }
            )
    cols = [*by, "event", "count", "miles", "episodes", "rate", "ci_low", "ci_high"]
    return pd.DataFrame(rows, columns=cols)


def change_rate(a, b):
    """Table I's 'Change Rate' ``(b - a) / a`` (e.g. a = without fallback, b = with fallback).

    Works on scalars, numpy arrays and pandas Series; NaN where ``a`` is 0 or NaN (undefined,
    including 0 -> 0) instead of raising or returning inf.
    """
    a_arr = np.asarray(a, dtype=float)
    b_arr = np.asarray(b, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(a_arr == 0.0, np.nan, (b_arr - a_arr) / np.where(a_arr == 0.0, 1.0, a_arr))
    if isinstance(b, pd.Series) or isinstance(a, pd.Series):
        index = a.index if isinstance(a, pd.Series) else b.index
        return pd.Series(out, index=index)
    return float(out) if out.ndim == 0 else out
