"""The stress report section (issue #13): per-adversary tables against a synthetic results frame
with known counts, the HTML section's numbers against them, and one real SUMO adversary scene."""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd
import pytest

from sncosim.metrics.rates import rate_ratio
from sncosim.report import stress
from sncosim.report.html import write_report
from sncosim.runner.store import ResultStore
from tests.test_report import parse as _elements

REPO = Path(__file__).resolve().parent.parent
NET = REPO / "networks" / "intersection" / "intersection.net.xml"
ROU = REPO / "networks" / "intersection" / "intersection.rou.xml"


def _row(i: int, planner: str, adversaries: str, **kw) -> dict:
    r = {"scenario": "s", "scene": i, "scene_id": f"s/{i:03d}", "planner": planner, "model": "", "seed": 1,
         "status": "ok", "error": "", "miles": 0.1, "duration_s": 20.0, "collision": False, "close_call": False,
         "discomfort_braking": False, "passiveness": False, "off_route": False, "collision_at_fault": False,
         "fallback_fraction": 0.2 if planner.endswith("+fallback") else math.nan, "route_completion": 1.0,
         "adversaries": adversaries, "adversary_acted": bool(adversaries), "adversary_log": "",
         "cause_ttc": 0, "cause_red_light": 0, "cell": f"c{i:03d}{planner.replace('+', 'P')}", "trace": "",
         "plans": ""}
    r.update(kw)
    return r


def frame() -> pd.DataFrame:
    """idm and idm+fallback on 10 scenes: 4 cut_in (2 at 0.5, 2 at 1), 3 jaywalker@1, 1 with both
    (cut_in@1;jaywalker@1), 2 without an adversary; one idm error row."""
    advs = ["cut_in@0.5", "cut_in@0.5", "cut_in@1", "cut_in@1", "jaywalker@1", "jaywalker@1", "jaywalker@1",
            "cut_in@1;jaywalker@1", "", ""]
    rows = []
    for i, a in enumerate(advs):
        # idm collides (at fault) in every cut_in@1 scene and in scene 4; idm+fallback only in scene 2 (not at
        # fault) and has a close call in scene 5; idm+fallback's adversary in scene 6 never acted.
        idm_col = a.startswith("cut_in@1") or "cut_in@1" in a or i == 4
        rows.append(_row(i, "idm", a, collision=idm_col, collision_at_fault=idm_col, miles=0.1 + 0.01 * i,
                         collision_time=30.0 if idm_col else math.nan))
        rows.append(_row(i, "idm+fallback", a, collision=i == 2, close_call=i == 5, miles=0.09 + 0.01 * i,
                         adversary_acted=bool(a) and i != 6, cause_ttc=3 * i, cause_red_light=1 if i == 7 else 0,
                         collision_time=31.0 if i == 2 else math.nan, close_call_time=25.0 if i == 5 else math.nan,
                         collision_detail="agent adv0_cut_in" if i == 2 else "",
                         close_call_detail="ttc 0.8 s" if i == 5 else ""))
    rows.append(_row(10, "idm", "cut_in@1", status="error", error="boom", miles=math.nan))
    return pd.DataFrame(rows)


def test_stress_rows_count_a_scene_under_each_of_its_kinds():
    rows = stress.stress_rows(frame())
    assert len(rows) == 2 * 11  # 10 ok scenes + the two-adversary scene once more, per planner; the error row out
    got = rows[rows["planner"] == "idm"].groupby("kind")["scene"].apply(sorted).to_dict()
    assert got == {"cut_in": [0, 1, 2, 3, 7], "jaywalker": [4, 5, 6, 7], stress.NO_ADVERSARY: [8, 9]}
    assert stress.parse_label("cut_in@0.5") == ("cut_in", 0.5)
    assert math.isnan(stress.parse_label("cut_in")[1])
    assert stress.has_adversaries(frame()) and not stress.has_adversaries(frame().assign(adversaries=""))
    assert not stress.has_adversaries(frame().drop(columns="adversaries"))


def test_kind_summary_and_ratio_match_the_counts():
    df = frame()
    rows = stress.stress_rows(df)
    summ = stress.kind_summary(rows).set_index(["kind", "planner"])
    assert list(summ.index.get_level_values("kind").unique()) == ["cut_in", "jaywalker", stress.NO_ADVERSARY]
    for (kind, planner), t in summ.iterrows():
        labels = df[df["planner"] == "idm+fallback"].set_index("scene")["adversaries"]
        scenes = [i for i, a in labels.items()
                  if kind in {x.split("@")[0] for x in a.split(";") if x} or (kind == stress.NO_ADVERSARY and not a)]
        g = df[(df["planner"] == planner) & (df["status"] == "ok") & df["scene"].isin(scenes)]
        assert t["scenes"] == len(g), (kind, planner)
        assert t["miles"] == pytest.approx(g["miles"].sum())
        assert t["acted"] == int(g["adversary_acted"].sum())
        for e in stress.STRESS_EVENTS:
            assert t[e] == int(g[e].sum())
            assert t[f"{e}_rate"] == pytest.approx(1000 * g[e].sum() / g["miles"].sum())
            assert t[f"{e}_ci_low"] <= t[f"{e}_rate"] <= t[f"{e}_ci_high"]
    assert summ.loc[("cut_in", "idm"), "collision"] == 3  # scenes 2, 3, 7
    assert summ.loc[("jaywalker", "idm+fallback"), "acted"] == 3  # scene 6's adversary never acted
    cmp = stress.kind_comparisons(rows).set_index(["kind", "event"])
    c = cmp.loc[("cut_in", "collision")]
    a, b = summ.loc[("cut_in", "idm")], summ.loc[("cut_in", "idm+fallback")]
    rr = rate_ratio(a["collision"], a["miles"], b["collision"], b["miles"])
    assert (c["base"], c["other"]) == ("idm", "idm+fallback")
    assert (c["ratio"], c["ratio_low"], c["ratio_high"]) == pytest.approx((rr.ratio, rr.ratio_low, rr.ratio_high))
    assert 0 < c["ratio"] < 1


def test_causes_sweep_and_worst_scene():
    rows = stress.stress_rows(frame())
    causes = stress.kind_causes(rows).set_index(["kind", "planner"])
    assert list(causes.columns) == ["red_light", "ttc"]  # sorted check names, all-zero checks dropped
    assert causes.loc[("cut_in", "idm+fallback"), "ttc"] == 3 * (0 + 1 + 2 + 3 + 7)
    assert causes.loc[("jaywalker", "idm+fallback"), "red_light"] == 1
    assert "idm" not in set(causes.index.get_level_values("planner"))
    sw = stress.sweep(rows)
    cut = sw[(sw["kind"] == "cut_in") & (sw["planner"] == "idm")]
    assert list(cut["intensity"]) == [0.5, 1.0]
    assert list(cut["count"]) == [0, 3]
    assert stress.NO_ADVERSARY not in set(sw["kind"])
    worst = stress.worst_remaining(rows).set_index(["kind", "planner"])
    assert worst.loc[("cut_in", "idm+fallback"), "scene_id"] == "s/002"
    assert worst.loc[("cut_in", "idm+fallback"), "event"] == "collision"
    assert worst.loc[("jaywalker", "idm+fallback"), "event"] == "close_call"  # the collision of scene 7 is not
    assert worst.loc[(stress.NO_ADVERSARY, "idm+fallback"), "cell"] == ""  # no event there


def _write(tmp: Path, df: pd.DataFrame) -> Path:
    store = ResultStore(tmp)
    store.root.mkdir(parents=True, exist_ok=True)
    for r in df.to_dict("records"):
        store.write_cell(r["cell"], r)
    store.assemble()
    store.write_manifest({"matrix": {"name": "stress-syn"}})
    return tmp


def test_html_section_shows_the_tables(tmp_path):
    df = frame()
    html = write_report(_write(tmp_path / "r", df)).read_text()
    assert "id='stress'" in html
    el = _elements(html)
    summ = stress.kind_summary(stress.stress_rows(df)).set_index(["kind", "planner"])
    rates = [e for e in el if "data-stress-kind" in e]
    assert len(rates) == len(summ) * len(stress.STRESS_EVENTS)
    for e in rates:
        t = summ.loc[(e["data-stress-kind"], e["data-planner"])]
        assert int(e["data-count"]) == t[e["data-event"]]
        assert float(e["data-rate"]) == pytest.approx(t[e["data-event"] + "_rate"])
    ratio = next(e for e in el if e.get("data-ratio-kind") == "cut_in" and e["data-event"] == "collision")
    c = stress.kind_comparisons(stress.stress_rows(df)).set_index(["kind", "event"]).loc[("cut_in", "collision")]
    assert float(ratio["data-ratio"]) == pytest.approx(c["ratio"])
    sweeps = {e["data-sweep"]: e["data-points"] for e in el if "data-sweep" in e}
    assert set(sweeps) == {"cut_in", "jaywalker"}
    assert "idm@0.5=0.0" in sweeps["cut_in"] and "idm@1=" in sweeps["cut_in"]
    # no traces: no scene page, so the worst scene is the command that writes its page
    assert "--scene c002idmPfallback" in html


def test_report_without_adversaries_has_no_stress_section(tmp_path):
    html = write_report(_write(tmp_path / "r", frame().assign(adversaries="", adversary_acted=False))).read_text()
    assert "id='stress'" not in html


def test_real_adversary_scene_links_its_worst_page(tmp_path):
    """One real cut-in scene (idm, idm+fallback) through the matrix: the section counts what the
    results say and links the worst idm+fallback scene's page when it had an event."""
    pytest.importorskip("libsumo")
    from sncosim.runner.matrix import run_matrix
    from sncosim.runner.spec import parse_matrix

    (tmp_path / "s.toml").write_text(
        f'name = "adv"\nnetwork = "{NET}"\nroute_files = ["{ROU}"]\nseeds = [3]\nwarmup_s = 55.0\n'
        'duration_s = 14.0\n[[ego]]\nroute = ["W_in", "E_out"]\n[[ego.adversaries]]\nkind = "cut_in"\n'
        'intensity = 1.0\n')
    spec = parse_matrix({"name": "adv", "scenarios": ["s.toml"], "planners": ["idm", "idm+fallback"]}, "adv",
                        tmp_path)
    run = run_matrix(spec, tmp_path / "out", executor="sequential", progress=False, report=True)
    assert run.failed == 0
    df = pd.read_parquet(tmp_path / "out" / "results.parquet")
    assert set(df["adversaries"]) == {"cut_in@1"}
    html = (tmp_path / "out" / "report.html").read_text()
    el = _elements(html)
    for p in ("idm", "idm+fallback"):
        acted = next(e for e in el if e.get("data-stress-acted") == f"cut_in|{p}")
        r = df[df["planner"] == p].iloc[0]
        assert int(acted["data-value"]) == int(bool(r["adversary_acted"]))
        col = next(e for e in el if e.get("data-stress-kind") == "cut_in" and e["data-planner"] == p
                   and e["data-event"] == "collision")
        assert int(col["data-count"]) == int(bool(r["collision"]))
    fb = df[df["planner"] == "idm+fallback"].iloc[0]
    worst = [e for e in el if e.get("data-worst") == "cut_in|idm+fallback"]
    had_event = any(bool(fb[e]) for e in stress.WORST_ORDER if e in fb)
    assert bool(worst) == had_event
    if worst:
        assert (tmp_path / "out" / worst[0]["href"]).is_file()


def test_text_summary_per_kind():
    from sncosim.report.text import stress_text

    text = stress_text(frame())
    lines = {ln.split()[0]: ln for ln in text.splitlines()[1:]}
    assert set(lines) == {"cut_in", "jaywalker", stress.NO_ADVERSARY}
    assert "idm 3/5 " in lines["cut_in"] and "idm+fallback 1/5 " in lines["cut_in"]
    assert "idm: x" in lines["cut_in"] and "idm: x" not in lines[stress.NO_ADVERSARY]  # no collisions: no ratio
    assert stress_text(frame().assign(adversaries="")) == ""
