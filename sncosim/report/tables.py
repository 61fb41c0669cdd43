"""The report's tables as pandas, computed from a results frame (one row per cell; schema:
docs/results.md) and the manifest: Table I (rates per 1,000 miles with their intervals), the
change rates of X+fallback vs X, time on the fallback and its causes (Fig. 6), events vs
training-set size (Fig. 3) and the per-scenario counts. Nothing here formats or renders
(:mod:`sncosim.report.html` and :mod:`sncosim.report.text` do).
"""

from __future__ import annotations

import hashlib
import math
import re
from dataclasses import dataclass

import pandas as pd

from sncosim.metrics.rates import compare_rates, event_rates
from sncosim.metrics.registry import EVENT_NAMES
from sncosim.planners.registry import split_fallback_name

REFERENCE_PLANNER = "expert"
EVENT_TITLES = {
    "collision": "Collisions",
    "close_call": "Close calls",
    "discomfort_braking": "Discomfort braking",
    "passiveness": "Passiveness",
    "off_route": "Deviation from route",
}
RATE_COLUMNS = ["planner", "event", "count", "miles", "episodes", "rate", "ci_low", "ci_high"]
# Keys of a checkpoint's metadata or model card that give its training-set size, in preference order.
SIZE_KEYS = ("train_hours", "data_hours", "dataset_hours", "hours", "train_samples", "n_samples", "samples",
             "train_scenes", "dataset_size", "training_set_size")


def ok_rows(df: pd.DataFrame) -> pd.DataFrame:
    """The successful cells (status 'ok')."""
    return df[df["status"] == "ok"] if len(df) else df


def _fallback_of(planner: str) -> str | None:
    """The base planner that ``planner`` wraps in the fallback ('ml' for 'ml+fallback' and for an
    ablation such as 'ml+fallback[no-legality]'), or None for a planner without the fallback."""
    try:
        base, wrapped, _ = split_fallback_name(planner)
    except ValueError:
        return None
    return base if wrapped else None


def _variants(base: str, planners) -> list[str]:
    """The fallback-wrapped variants of ``base`` among ``planners``: the plain one, then ablations."""
    return sorted((p for p in planners if _fallback_of(p) == base), key=lambda p: (p != f"{base}+fallback", p))


def planner_order(planners) -> list[str]:
    """X, X+fallback (and X's ablations) first (in name order), then the rest, the expert reference last."""
    planners = sorted(set(planners))
    out = []
    for p in planners:
        if _fallback_of(p) is not None or p == REFERENCE_PLANNER:
            continue
        out += [p, *_variants(p, planners)]
    out += [p for p in planners if _fallback_of(p) is not None and p not in out]
    if REFERENCE_PLANNER in planners:
        out.append(REFERENCE_PLANNER)
    return out


# ------------------------------------------------------------------ Table I


def table_one(df: pd.DataFrame) -> tuple[pd.DataFrame, list[tuple[str, str]]]:
    """Rates of the successful cells by planner (event_rates rows) and the (X, X+fallback) pairs."""
    ok = ok_rows(df)
    if ok.empty:
        return pd.DataFrame(columns=RATE_COLUMNS), []
    rates = event_rates(ok, by=("planner",))
    present = set(ok["planner"])
    pairs = [(p, v) for p in sorted(present) if _fallback_of(p) is None for v in _variants(p, present)]
    return rates, pairs


def rate_of(rates: pd.DataFrame, planner: str, event: str) -> pd.Series:
    """The event_rates row of one (planner, event)."""
    return rates[(rates["planner"] == planner) & (rates["event"] == event)].iloc[0]


def pair_comparison(rates: pd.DataFrame, base: str, other: str) -> pd.DataFrame:
    """Table I's change rate of ``other`` vs ``base`` per event (index: event, in EVENT_NAMES
    order) with its exact interval, two-sided p-value and ``significant`` (at 5 %):
    :func:`sncosim.metrics.rates.compare_rates`."""
    return compare_rates(rates, base, other).set_index("event").reindex(list(EVENT_NAMES))


def planner_pairs(planners) -> list[tuple[str, str]]:
    """Every (base, other) pair of planners, base before other in :func:`planner_order`."""
    order = planner_order(planners)
    return [(a, b) for i, a in enumerate(order) for b in order[i + 1:]]


def pairwise_comparisons(rates: pd.DataFrame) -> pd.DataFrame:
    """:func:`pair_comparison` rows of every :func:`planner_pairs` pair (columns of
    ``compare_rates``), for the report's all-pairs table."""
    frames = [compare_rates(rates, a, b) for a, b in planner_pairs(rates["planner"].unique())]
    frames = [f for f in frames if not f.empty]
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()


def failed_cells(df: pd.DataFrame) -> dict[str, int]:
    """Number of cells with status other than 'ok', by planner."""
    return df[df["status"] != "ok"].groupby("planner").size().to_dict() if len(df) else {}


# ------------------------------------------------------------------ Fig. 6: time on the fallback, causes


def fallback_rows(df: pd.DataFrame) -> pd.DataFrame | None:
    """The successful cells of planners with a fallback layer (fallback_fraction not NaN); None
    when there is nothing to say (no successful cell or no fallback_fraction column)."""
    ok = ok_rows(df)
    if ok.empty or "fallback_fraction" not in ok:
        return None
    return ok[pd.to_numeric(ok["fallback_fraction"], errors="coerce").notna()]


def fallback_table(fb: pd.DataFrame) -> pd.DataFrame:
    """Per planner (planner_order) of :func:`fallback_rows`: ``share`` of the driving time on the
    fallback, ``scenes_on`` (scenes that used it), ``scenes``, ``driving_s`` (s)."""
    rows = []
    for p in planner_order(fb["planner"].unique()):
        g = fb[fb["planner"] == p]
        dur = pd.to_numeric(g["duration_s"], errors="coerce").fillna(0.0)
        frac = pd.to_numeric(g["fallback_fraction"], errors="coerce").fillna(0.0)
        share = float((frac * dur).sum() / dur.sum()) if dur.sum() > 0 else math.nan
        rows.append({"planner": p, "share": share, "scenes_on": int((frac > 0).sum()), "scenes": len(g),
                     "driving_s": float(dur.sum())})
    return pd.DataFrame(rows, columns=["planner", "share", "scenes_on", "scenes", "driving_s"])


def fallback_causes(fb: pd.DataFrame, planner: str) -> list[tuple[str, int]]:
    """(cause, failed-check steps) of one planner, most frequent first (then by name); zeros dropped."""
    g = fb[fb["planner"] == planner]
    cause_cols = sorted(c for c in fb.columns if c.startswith("cause_"))
    counts = {c[len("cause_"):]: int(pd.to_numeric(g[c], errors="coerce").fillna(0).sum()) for c in cause_cols}
    return sorted(((k, v) for k, v in counts.items() if v > 0), key=lambda kv: (-kv[1], kv[0]))


# ------------------------------------------------------------------ Fig. 3: events vs training-set size


@dataclass(frozen=True)
class CheckpointTable:
    """Fig. 3's data: checkpoints in x order with their x value and label, the x unit, the base
    planners run with several checkpoints, rates by (planner, model), and open-loop ADE rows."""

    order: list[str]  # model names in x order ('' = the default checkpoint first)
    x: dict[str, float]  # training-set size, or the position when a size is missing
    labels: dict[str, str]
    unit: str  # the SIZE_KEYS key the sizes came from, or 'checkpoint'
    all_sized: bool
    sizes: dict[str, float | None]
    base_planners: list[str]
    rates: pd.DataFrame  # event_rates by ("planner", "model")
    ade: list[tuple[str, dict[str, float]]]  # (model, {metadata key: ADE m}) for checkpoints that have one

    def series(self, event: str, planner: str) -> list[tuple[float, float]]:
        """(x, rate per 1k miles) of ``planner`` for ``event`` over the checkpoints it ran with."""
        r = self.rates[(self.rates["planner"] == planner) & (self.rates["event"] == event)]
        return [(self.x[m], float(r[r["model"] == m]["rate"].iloc[0])) for m in self.order if (r["model"] == m).any()]


def model_size(info: dict) -> tuple[float | None, str]:
    """A checkpoint's training-set size and the key it came from (card first, then metadata)."""
    for src in ("card", "meta"):
        d = info.get(src) or {}
        for k in SIZE_KEYS:
            v = d.get(k)
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                return float(v), k
    return None, ""


def model_ade(info: dict) -> dict[str, float]:
    """Open-loop ADE entries (keys ``[val_|test_]ade*``) of a checkpoint's metadata and card (m)."""
    out = {}
    for src in ("meta", "card"):
        d = info.get(src) or {}
        for k, v in d.items():
            if re.match(r"^(val_|test_)?ade", str(k), re.I) and isinstance(v, (int, float)) and not isinstance(v, bool):
                out[str(k)] = float(v)
    return out


def checkpoint_table(df: pd.DataFrame, manifest: dict) -> CheckpointTable | None:
    """Fig. 3's data, or None with fewer than two checkpoints or no base planner run with several."""
    ok = ok_rows(df)
    models = [m for m in sorted(set(df["model"])) if m] if len(df) else []
    if len(set(df["model"])) < 2 if len(df) else True:
        return None
    info = manifest.get("models", {})
    sized = {m: model_size(info.get(m, {})) for m in models}
    all_sized = all(s is not None for s, _ in sized.values())
    order = sorted(models, key=lambda m: (sized[m][0] if all_sized else 0, m))
    if "" in set(df["model"]):
        order = ["", *order]
    x = {m: (sized[m][0] if all_sized and m else float(i)) for i, m in enumerate(order)}
    unit = next((k for _, k in sized.values() if k), "") if all_sized else "checkpoint"
    base_planners = sorted({p for p in ok["planner"] if _fallback_of(p) is None
                            and ok.loc[ok["planner"] == p, "model"].nunique() > 1})
    if not base_planners:
        return None
    ade = [(m, a) for m in order if (a := model_ade(info.get(m, {})))]
    return CheckpointTable(order=order, x=x, labels={m: (m or "default") for m in order}, unit=unit,
                           all_sized=all_sized, sizes={m: s for m, (s, _) in sized.items()},
                           base_planners=base_planners, rates=event_rates(ok, by=("planner", "model")), ade=ade)


# ------------------------------------------------------------------ per scenario


def scenario_table(df: pd.DataFrame) -> pd.DataFrame:
    """Per (scenario, planner), in name order: ``scenes`` (ok), ``errors``, ``miles`` (ok), one
    count of scenes per event, ``fallback_mean`` (mean fallback share of the ok scenes; NaN
    without a fallback)."""
    rows = []
    for (sc, p), g in df.groupby(["scenario", "planner"], sort=True):
        okg = ok_rows(g)
        fb = pd.to_numeric(okg["fallback_fraction"], errors="coerce")
        rows.append({
            "scenario": sc, "planner": p, "scenes": len(okg), "errors": len(g) - len(okg),
            "miles": okg["miles"].sum(),
            **{e: int(okg[e].fillna(False).astype(bool).sum()) for e in EVENT_NAMES},
            "fallback_mean": fb.mean() if fb.notna().any() else math.nan,
        })
    return pd.DataFrame(rows, columns=["scenario", "planner", "scenes", "errors", "miles", *EVENT_NAMES,
                                       "fallback_mean"])


# ------------------------------------------------------------------ which cells get a scene page


def _scene_rank(scene_id: str) -> str:
    """A stable pseudo-random order of scenes (SHA-1 of the id): the same sample on every machine."""
    return hashlib.sha1(scene_id.encode()).hexdigest()


def page_cells(df: pd.DataFrame, sample_scenes: int) -> list[str]:
    """Cell ids that get a scene page by default, in results order: every ok cell with one of the
    five events, and every ok cell of ``sample_scenes`` scenes drawn from the others (the first by
    :func:`_scene_rank`, so the same folder always gives the same sample; all planners of a sampled
    scene, to compare them)."""
    ok = ok_rows(df)
    if ok.empty:
        return []
    events = [e for e in EVENT_NAMES if e in ok]
    fired = ok[events].astype(float).fillna(0.0).astype(bool) if events else None
    has_event = fired.any(axis=1) if fired is not None else pd.Series(False, index=ok.index)
    quiet = sorted(set(ok.loc[~has_event, "scene_id"].astype(str)) - set(ok.loc[has_event, "scene_id"].astype(str)),
                   key=_scene_rank)[:max(0, sample_scenes)]
    chosen = has_event | ok["scene_id"].astype(str).isin(quiet)
    return list(ok.loc[chosen, "cell"].astype(str))
