"""Event rates per 1,000 miles, Garwood intervals, change rate and the exact rate-ratio test,
checked against sums computed here by hand (math.comb, math.exp), not against scipy."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sncosim.metrics.rates import (
    CONFIDENCE,
    change_rate,
    compare_rates,
    event_rates,
    poisson_interval,
    rate_ratio,
)
from sncosim.metrics.registry import EVENT_NAMES


def poisson_cdf(k: int, mu: float) -> float:
    """P(X <= k) for X ~ Poisson(mu), summed directly."""
    return sum(math.exp(-mu + j * math.log(mu) - math.lgamma(j + 1)) for j in range(k + 1))


# ------------------------------------------------------------------------------------ Garwood
def test_garwood_zero_events():
    lo, hi = poisson_interval(0)
    assert lo == 0.0
    assert hi == pytest.approx(-math.log(0.025), rel=1e-10)  # 3.68888


@pytest.mark.parametrize(
    "k, lo, hi",
    [(1, 0.0253, 5.5716), (5, 1.6235, 11.6683), (10, 4.7954, 18.3904), (20, 12.2165, 30.8884)],
)
def test_garwood_tabulated(k, lo, hi):
    got = poisson_interval(k)
    assert got[0] == pytest.approx(lo, abs=1e-4) and got[1] == pytest.approx(hi, abs=1e-4)


@pytest.mark.parametrize("k", [0, 1, 3, 7, 50])
def test_garwood_defining_identities(k):
    lo, hi = poisson_interval(k)
    assert poisson_cdf(k, hi) == pytest.approx(0.025, rel=1e-8)  # P(X <= k | hi) = alpha / 2
    if k > 0:
        assert 1.0 - poisson_cdf(k - 1, lo) == pytest.approx(0.025, rel=1e-8)  # P(X >= k | lo) = alpha / 2


def test_garwood_other_confidence():
    lo, hi = poisson_interval(0, confidence=0.9)
    assert hi == pytest.approx(-math.log(0.05))
    with pytest.raises(ValueError):
        poisson_interval(-1)
    with pytest.raises(ValueError):
        poisson_interval(3, confidence=1.0)


def test_garwood_large_count_matches_wilson_hilferty():
    # chi2 quantile (Wilson-Hilferty) / 2 = gamma quantile; WH is accurate to ~1e-4 relative at 2k = 2000
    k, z = 1000, 1.959963984540054
    nu = 2 * k + 2
    wh = nu * (1 - 2 / (9 * nu) + z * math.sqrt(2 / (9 * nu))) ** 3 / 2
    assert poisson_interval(k)[1] == pytest.approx(wh, rel=1e-4)


# ------------------------------------------------------------------------------------ rates
def rows(planner: str, n: int, miles_each: float, events: dict[str, int]) -> list[dict]:
    out = []
    for i in range(n):
        r = {"planner": planner, "miles": miles_each}
        for e in EVENT_NAMES:
            r[e] = i < events.get(e, 0)
        out.append(r)
    return out


def test_zero_events_in_ten_miles():
    df = pd.DataFrame(rows("ml", 10, 1.0, {}))
    out = event_rates(df)
    col = out[out.event == "collision"].iloc[0]
    assert col["count"] == 0 and col["miles"] == pytest.approx(10.0) and col["episodes"] == 10
    assert col["rate"] == 0.0 and col["ci_low"] == 0.0
    assert col["ci_high"] == pytest.approx(368.888, abs=1e-3)  # 3.689 / 10 * 1000


def test_five_events_in_hundred_miles():
    df = pd.DataFrame(rows("ml", 20, 5.0, {"close_call": 5}))
    out = event_rates(df).set_index("event")
    cc = out.loc["close_call"]
    assert cc["count"] == 5 and cc["rate"] == pytest.approx(50.0)
    assert cc["ci_low"] == pytest.approx(16.23, abs=0.01) and cc["ci_high"] == pytest.approx(116.68, abs=0.01)
    assert list(out.index) == list(EVENT_NAMES)


def test_rates_grouped_by_planner_and_pooled():
    df = pd.DataFrame(rows("ml", 10, 2.0, {"collision": 4}) + rows("safetynet", 10, 2.0, {"collision": 1}))
    out = event_rates(df)
    col = out[out.event == "collision"].set_index("planner")
    assert col.loc["ml", "rate"] == pytest.approx(200.0) and col.loc["safetynet", "rate"] == pytest.approx(50.0)
    assert set(out.columns) == {"planner", "event", "count", "miles", "episodes", "rate", "ci_low", "ci_high"}
    pooled = event_rates(df, by=()).set_index("event")
    assert pooled.loc["collision", "count"] == 5 and pooled.loc["collision", "miles"] == pytest.approx(40.0)
    table = out.pivot(index="event", columns="planner", values="rate")
    assert change_rate(table.loc["collision", "ml"], table.loc["collision", "safetynet"]) == pytest.approx(-0.75)


def test_rates_zero_miles_and_nan_events():
    df = pd.DataFrame({"planner": ["a", "a"], "miles": [0.0, 0.0], "collision": [True, np.nan]})
    out = event_rates(df, events=["collision"])
    assert out.loc[0, "count"] == 1 and math.isnan(out.loc[0, "rate"]) and math.isnan(out.loc[0, "ci_high"])


def test_rates_by_two_columns():
    df = pd.DataFrame(rows("ml", 4, 1.0, {"off_route": 2}))
    df["hours"] = [5, 5, 300, 300]
    out = event_rates(df, by=("planner", "hours"), events=["off_route"])
    assert list(out["count"]) == [2, 0] and list(out["hours"]) == [5, 300]


# ------------------------------------------------------------------------------------ change rate
def test_change_rate():
    assert change_rate(100.0, 5.0) == pytest.approx(-0.95)
    assert change_rate(10.0, 12.95) == pytest.approx(0.295)
    assert math.isnan(change_rate(0.0, 3.0)) and math.isnan(change_rate(0.0, 0.0))
    assert math.isnan(change_rate(math.nan, 1.0))
    arr = change_rate(np.array([2.0, 0.0]), np.array([1.0, 1.0]))
    assert arr[0] == pytest.approx(-0.5) and math.isnan(arr[1])
    s = change_rate(pd.Series([4.0, 0.0], index=["x", "y"]), pd.Series([2.0, 1.0], index=["x", "y"]))
    assert list(s.index) == ["x", "y"] and s["x"] == pytest.approx(-0.5) and math.isnan(s["y"])


# ------------------------------------------------------------------------------------ rate ratio
def binom_cdf(k: int, n: int, p: float) -> float:
    """P(X <= k) for X ~ Binomial(n, p), summed directly."""
    return sum(math.comb(n, j) * p**j * (1 - p) ** (n - j) for j in range(k + 1))


def test_rate_ratio_issue_case_six_vs_two():
    # issue 9: 6 collisions in 2.7 mi without the fallback, 2 in 2.2 mi with it. Given n = 8, the count
    # with the fallback is Binomial(8, 2.2 / 4.9) under equal rates: P(K <= 2) = 0.2219 (one-sided).
    rr = rate_ratio(6, 2.7, 2, 2.2)
    one_sided = binom_cdf(2, 8, 2.2 / 4.9)
    assert one_sided == pytest.approx(0.2219, abs=1e-4)
    assert rr.p_value == pytest.approx(2 * one_sided, rel=1e-12)  # upper tail P(K >= 2) = 0.94 is larger
    assert rr.ratio == pytest.approx((2 / 2.2) / (6 / 2.7)) and rr.change == pytest.approx(-0.5909, abs=1e-4)
    assert rr.change == pytest.approx(change_rate(6 / 2.7, 2 / 2.2))
    assert not rr.significant
    assert rr.ratio_low < rr.ratio < 1.0 < rr.ratio_high  # the interval holds 1: not significant


@pytest.mark.parametrize("ka, ma, kb, mb", [(6, 2.7, 2, 2.2), (30, 10.0, 5, 12.0), (1, 1.0, 9, 0.5), (4, 3.0, 0, 3.0)])
def test_rate_ratio_interval_defining_identities(ka, ma, kb, mb):
    # Clopper-Pearson on pi = theta mb / (ma + theta mb): P(K >= kb | lo) = P(K <= kb | hi) = alpha / 2
    rr = rate_ratio(ka, ma, kb, mb)
    n, alpha = ka + kb, 1 - CONFIDENCE

    def pi(theta: float) -> float:
        return theta * mb / (ma + theta * mb)

    if kb > 0:
        assert 1 - binom_cdf(kb - 1, n, pi(rr.ratio_low)) == pytest.approx(alpha / 2, rel=1e-7)
    else:
        assert rr.ratio_low == 0.0
    if ka > 0:
        assert binom_cdf(kb, n, pi(rr.ratio_high)) == pytest.approx(alpha / 2, rel=1e-7)
    else:
        assert rr.ratio_high == math.inf
    assert rr.change_low == pytest.approx(rr.ratio_low - 1) and rr.change_high == pytest.approx(rr.ratio_high - 1)


def test_rate_ratio_clear_difference_is_significant():
    # 30 events in 10 mi vs 5 in 12 mi: P(K <= 5 | n = 35, pi0 = 12/22) = 7.6e-7 by the hand sum
    rr = rate_ratio(30, 10.0, 5, 12.0)
    assert rr.p_value == pytest.approx(2 * binom_cdf(5, 35, 12 / 22), rel=1e-10)
    assert rr.p_value < 1e-5 and rr.significant and rr.ratio_high < 1.0


def test_rate_ratio_edge_cases():
    none = rate_ratio(0, 1.0, 0, 2.0)
    assert math.isnan(none.ratio) and none.p_value == 1.0 and not none.significant
    assert (none.ratio_low, none.ratio_high) == (0.0, math.inf)
    only_b = rate_ratio(0, 1.0, 10, 1.0)  # 0 -> 10 in equal miles: p = 2 * 0.5^10
    assert only_b.ratio == math.inf and only_b.p_value == pytest.approx(2 * 0.5**10) and only_b.significant
    assert only_b.ratio_high == math.inf and only_b.ratio_low > 1.0
    no_miles = rate_ratio(3, 0.0, 1, 1.0)
    assert math.isnan(no_miles.p_value) and math.isnan(no_miles.ratio) and not no_miles.significant
    assert rate_ratio(5, 1.0, 5, 1.0).p_value == 1.0  # identical: both tails >= 0.5
    with pytest.raises(ValueError):
        rate_ratio(-1, 1.0, 0, 1.0)


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 60), st.floats(0.05, 50.0), st.integers(0, 60), st.floats(0.05, 50.0))
def test_p_value_agrees_with_interval(ka, ma, kb, mb):
    # the two-sided p-value is the test that the central interval inverts: p < 5 % iff 1 is outside
    rr = rate_ratio(ka, ma, kb, mb)
    assert 0.0 <= rr.p_value <= 1.0 and rr.ratio_low <= rr.ratio_high
    if abs(rr.p_value - (1 - CONFIDENCE)) > 1e-9 and ka + kb > 0:
        assert rr.significant == (not rr.ratio_low <= 1.0 <= rr.ratio_high)
    # swapping the planners inverts the ratio and keeps the p-value
    sw = rate_ratio(kb, mb, ka, ma)
    assert sw.p_value == pytest.approx(rr.p_value, rel=1e-9, abs=1e-15)


def test_compare_rates_any_two_planners():
    df = pd.DataFrame(rows("ml", 27, 0.1, {"collision": 6, "close_call": 1})
                      + rows("ml+fallback", 22, 0.1, {"collision": 2})
                      + rows("idm", 10, 0.1, {}))
    rates = event_rates(df)
    cmp = compare_rates(rates, "ml", "ml+fallback").set_index("event")
    assert list(cmp.index) == list(EVENT_NAMES)
    col = cmp.loc["collision"]
    assert (col["count_base"], col["count_other"]) == (6, 2)
    assert col["miles_base"] == pytest.approx(2.7) and col["miles_other"] == pytest.approx(2.2)
    assert col["p_value"] == pytest.approx(2 * binom_cdf(2, 8, 2.2 / 4.9)) and not col["significant"]
    assert col["change"] == pytest.approx(-0.5909, abs=1e-4)
    assert math.isnan(cmp.loc["off_route", "change"]) and cmp.loc["off_route", "p_value"] == 1.0
    other = compare_rates(rates, "idm", "ml").set_index("event")
    assert math.isnan(other.loc["collision", "change"])  # idm had none: change undefined, p still defined
    assert other.loc["collision", "p_value"] == pytest.approx(2 * (1 - binom_cdf(5, 6, 2.7 / 3.7)))
