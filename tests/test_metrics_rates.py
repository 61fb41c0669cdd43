"""Event rates per 1,000 miles, Garwood intervals, change rate (pure, no scipy)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from sncosim.metrics.rates import change_rate, event_rates, gamma_p, gamma_quantile, poisson_interval
from sncosim.metrics.registry import EVENT_NAMES


def poisson_cdf(k: int, mu: float) -> float:
    """P(X <= k) for X ~ Poisson(mu), summed directly."""
    return sum(math.exp(-mu + j * math.log(mu) - math.lgamma(j + 1)) for j in range(k + 1))


# ------------------------------------------------------------------------------------ gamma
@pytest.mark.parametrize("a, x", [(1.0, 0.5), (1.0, 3.0), (5.0, 2.0), (5.0, 9.0), (0.5, 0.1), (100.0, 90.0)])
def test_gamma_p_against_closed_forms(a, x):
    if a == 1.0:
        expected = 1.0 - math.exp(-x)
    elif a == 0.5:
        expected = math.erf(math.sqrt(x))
    else:  # integer a: P(a, x) = 1 - PoissonCDF(a - 1; x)
        expected = 1.0 - poisson_cdf(int(a) - 1, x)
    assert gamma_p(a, x) == pytest.approx(expected, rel=1e-10, abs=1e-13)


def test_gamma_quantile_roundtrip():
    for a in (0.7, 1.0, 3.0, 20.0, 500.0):
        for p in (0.001, 0.025, 0.5, 0.975, 0.999):
            assert gamma_p(a, gamma_quantile(p, a)) == pytest.approx(p, rel=1e-9)
    assert gamma_quantile(0.0, 3.0) == 0.0


def test_gamma_quantile_matches_wilson_hilferty_for_large_counts():
    # chi2 quantile (Wilson-Hilferty) / 2 = gamma quantile; WH is accurate to ~1e-3 at 2k = 2000
    k, z = 1000, 1.959963984540054
    nu = 2 * k + 2
    wh = nu * (1 - 2 / (9 * nu) + z * math.sqrt(2 / (9 * nu))) ** 3 / 2
    assert gamma_quantile(0.975, k + 1) == pytest.approx(wh, rel=1e-4)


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
