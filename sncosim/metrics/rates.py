"""Event rates per 1,000 miles with exact Poisson (Garwood) confidence intervals, Table I's change
rate, and an exact test and interval for the ratio of two rates (Vitelli et al. 2022, SafetyNet:
"All metrics are reported as the total number of events per 1000 miles"; Table I "Change Rate").

Pure functions over a pandas DataFrame of results rows, one row per episode, with columns
``planner`` (or whatever ``by`` names), ``miles`` and one bool column per event name (the rows
:func:`sncosim.metrics.score.score_episode` makes).

Rate interval: the event count k over the total miles is treated as Poisson; the exact (Garwood
1936) interval for its mean is ``[G^-1(alpha/2; k), G^-1(1 - alpha/2; k + 1)]`` with ``G^-1(p; a)``
the quantile of a Gamma(shape a, scale 1) (``scipy.stats.gamma.ppf``; the same as
``chi2.ppf(p, 2k) / 2``).

Rate ratio (two planners, counts ``k_a``, ``k_b`` in ``m_a``, ``m_b`` miles): conditional on the
total ``n = k_a + k_b``, ``k_b ~ Binomial(n, pi)`` with ``pi = theta m_b / (m_a + theta m_b)`` and
``theta = rate_b / rate_a`` (the exact conditional test of two Poisson counts, Przyborowski &
Wilenski 1940; Breslow & Day 1987, vol. II sec. 2.2). The interval for ``theta`` maps the
Clopper-Pearson interval for ``pi`` (``scipy.stats.binomtest(...).proportion_ci(method="exact")``)
through ``theta = pi m_a / ((1 - pi) m_b)``; the two-sided p-value of ``theta = 1`` is twice the
smaller exact one-sided binomial tail at ``pi0 = m_b / (m_a + m_b)`` (capped at 1): the test that
the central interval inverts, so ``p < 1 - confidence`` exactly when the interval excludes 1.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import stats

from sncosim.metrics.registry import EVENT_NAMES
from sncosim.paper import RATE_PER_MILES

CONFIDENCE = 0.95  # two-sided level of every interval; significance level = 1 - CONFIDENCE


def poisson_interval(k: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Exact (Garwood) two-sided interval for a Poisson mean after observing ``k`` events."""
    if k < 0:
        raise ValueError("k must be >= 0")
    if not 0.0 < confidence < 1.0:
        raise ValueError("confidence must be in (0, 1)")
    alpha = 1.0 - confidence
    lower = 0.0 if k == 0 else float(stats.gamma.ppf(alpha / 2.0, k))
    upper = float(stats.gamma.ppf(1.0 - alpha / 2.0, k + 1))
    return lower, upper


@dataclass(frozen=True)
class RateRatio:
    """Rate of b over rate of a (events per mile each), with its exact interval and p-value.

    ``ratio`` is ``(k_b / m_b) / (k_a / m_a)``: ``inf`` when only b had events, NaN when neither
    had any or either drove 0 miles. ``change`` = ratio - 1 is Table I's change rate (b vs a),
    ``change_low`` / ``change_high`` its interval. ``p_value`` is two-sided for ratio = 1 (1.0
    without events; NaN with 0 miles).
    """

    count_a: int
    miles_a: float
    count_b: int
    miles_b: float
    ratio: float
    ratio_low: float
    ratio_high: float
    p_value: float
    confidence: float = CONFIDENCE

    @property
    def change(self) -> float:
        return self.ratio - 1.0

    @property
    def change_low(self) -> float:
        return self.ratio_low - 1.0

    @property
    def change_high(self) -> float:
        return self.ratio_high - 1.0

    @property
    def significant(self) -> bool:
        """p < 1 - confidence (False when the p-value is undefined)."""
        return bool(self.p_value < 1.0 - self.confidence)


def rate_ratio(count_a: int, miles_a: float, count_b: int, miles_b: float,
               confidence: float = CONFIDENCE) -> RateRatio:
    """Exact conditional (binomial) comparison of two Poisson rates: b's rate over a's (module doc)."""
    count_a, count_b = int(count_a), int(count_b)
    miles_a, miles_b = float(miles_a), float(miles_b)
    if count_a < 0 or count_b < 0:
        raise ValueError("counts must be >= 0")
    if not 0.0 < confidence < 1.0:
        raise ValueError("confidence must be in (0, 1)")
    nan = math.nan
    if not (miles_a > 0.0 and miles_b > 0.0 and math.isfinite(miles_a) and math.isfinite(miles_b)):
        return RateRatio(count_a, miles_a, count_b, miles_b, nan, nan, nan, nan, confidence)
    n = count_a + count_b
    if n == 0:
        return RateRatio(count_a, miles_a, count_b, miles_b, nan, 0.0, math.inf, 1.0, confidence)
    exposure = miles_a / miles_b

    def theta(pi: float) -> float:
        return math.inf if pi >= 1.0 else pi / (1.0 - pi) * exposure

    ci = stats.binomtest(count_b, n).proportion_ci(confidence_level=confidence, method="exact")
    pi0 = miles_b / (miles_a + miles_b)
    tails = min(float(stats.binom.cdf(count_b, n, pi0)), float(stats.binom.sf(count_b - 1, n, pi0)))
    ratio = math.inf if count_a == 0 else (count_b / miles_b) / (count_a / miles_a)
    return RateRatio(count_a, miles_a, count_b, miles_b, ratio, theta(float(ci.low)), theta(float(ci.high)),
                     min(1.0, 2.0 * tails), confidence)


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


COMPARISON_COLUMNS = ["event", "base", "other", "count_base", "miles_base", "count_other", "miles_other",
                      "change", "change_low", "change_high", "ratio", "ratio_low", "ratio_high", "p_value",
                      "significant"]


def compare_rates(rates: pd.DataFrame, base: str, other: str, column: str = "planner",
                  confidence: float = CONFIDENCE) -> pd.DataFrame:
    """``other`` against ``base`` for every event of an :func:`event_rates` frame grouped by
    ``column``: one row per event (COMPARISON_COLUMNS; ``change`` as :func:`change_rate`, NaN
    where base's count is 0, its interval and p-value from :func:`rate_ratio`)."""
    a = rates[rates[column] == base].set_index("event")
    b = rates[rates[column] == other].set_index("event")
    rows = []
    for e in [e for e in a.index if e in b.index]:
        rr = rate_ratio(a.at[e, "count"], a.at[e, "miles"], b.at[e, "count"], b.at[e, "miles"], confidence)
        rows.append({"event": e, "base": base, "other": other, "count_base": rr.count_a, "miles_base": rr.miles_a,
                     "count_other": rr.count_b, "miles_other": rr.miles_b,
                     "change": change_rate(a.at[e, "rate"], b.at[e, "rate"]), "change_low": rr.change_low,
                     "change_high": rr.change_high, "ratio": rr.ratio, "ratio_low": rr.ratio_low,
                     "ratio_high": rr.ratio_high, "p_value": rr.p_value, "significant": rr.significant})
    return pd.DataFrame(rows, columns=COMPARISON_COLUMNS)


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
