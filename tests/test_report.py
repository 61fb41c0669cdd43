"""The HTML report: Table I against results.parquet, scene pages in real headless Chromium."""

from __future__ import annotations

import json
import math
import re
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import pandas as pd
import pytest

from sncosim.metrics.rates import change_rate, event_rates, rate_ratio
from sncosim.metrics.registry import EVENT_NAMES
from sncosim.report.html import write_report
from sncosim.report.text import table_one_text
from sncosim.runner.store import ResultStore

REPO = Path(__file__).resolve().parent.parent
CHROMIUM = next((shutil.which(b) for b in ("chromium", "chromium-browser", "google-chrome") if shutil.which(b)), None)
needs_chromium = pytest.mark.skipif(CHROMIUM is None, reason="no chromium binary on PATH (apt-get install chromium)")


def chromium(tmp: Path, url: Path, *extra: str) -> str:
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
           "--no-first-run", "--disable-component-update", "--disable-sync", f"--user-data-dir={tmp / 'chrome'}",
           *extra, url.resolve().as_uri()]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=90).stdout


class Cells(HTMLParser):
    """Collects the attributes of every element with a data-* attribute."""

    def __init__(self):
        super().__init__()
        self.elements: list[dict] = []

    def handle_starttag(self, tag, attrs):
        d = dict(attrs)
        if any(k.startswith("data-") for k in d):
            self.elements.append({"tag": tag, **d})


def parse(dom: str) -> list[dict]:
    p = Cells()
    p.feed(dom)
    return p.elements


@pytest.fixture(scope="module")
def results_dir(tmp_path_factory) -> Path:
    """A real (tiny) matrix run: 2 scenes x idm, expert."""
    pytest.importorskip("libsumo")
    from sncosim.runner.matrix import run_matrix
    from sncosim.runner.spec import parse_matrix

    tmp = tmp_path_factory.mktemp("rep")
    from tests.test_matrix import scenario_file

    scenario_file(tmp, "s", duration_s=4.0, warmup_s=5.0, egos=2)
    spec = parse_matrix({"name": "rep", "scenarios": ["s.toml"], "planners": ["idm", "expert"]}, "rep", tmp)
    run = run_matrix(spec, tmp / "out", executor="sequential", progress=False, report=True)
    assert run.failed == 0 and run.report is not None
    return tmp / "out"


def synthetic(tmp: Path) -> Path:
    """A results folder without traces: planners with and without the fallback, causes, models."""
    rows = []
    for i in range(12):
        for planner, model in (("ml", "m5.pt"), ("ml+fallback", "m5.pt"), ("ml", "m50.pt"), ("ml+fallback", "m50.pt"),
                               ("idm", ""), ("expert", "")):
            fb = planner.endswith("+fallback")
            rows.append({
                "scenario": "x", "scene": i, "scene_id": f"x/{i:03d}", "planner": planner, "model": model, "seed": 1,
                "status": "error" if (i == 11 and planner == "idm") else "ok", "error": "",
                "miles": 0.01 + 0.001 * i, "duration_s": 25.0,
                "collision": (i % (7 if fb else 3)) == 0, "close_call": i % 4 == 1, "discomfort_braking": i % 5 == 0,
                "passiveness": fb and i % 2 == 0, "off_route": False,
                "fallback_fraction": 0.1 * (i % 3) if fb else math.nan, "route_completion": 0.8,
                "cause_collision_agent": 3 * i if fb else 0, "cause_red_light": 2 if fb else 0,
                "cell": f"c{i}{planner}{model}", "trace": "", "plans": "",
            })
    store = ResultStore(tmp)
    store.root.mkdir(parents=True, exist_ok=True)
    for r in rows:
        store.write_cell(r["cell"], r)
    store.assemble()
    store.write_manifest({"matrix": {"name": "syn", "scenario_files": {"x": "scenarios/x.toml"}},
                          "models": {"m5.pt": {"meta": {"train_hours": 5, "ade_1s": 0.24}},
                                     "m50.pt": {"meta": {"train_hours": 50, "ade_1s": 0.14}}}})
    return tmp


def check_table_one(elements: list[dict], df: pd.DataFrame, pairs: set | None = None) -> int:
    """Check every data-rate / data-change element against results.parquet; count them (and
    collect the (base, other) pairs of the change cells in ``pairs``)."""
    ok = df[df["status"] == "ok"]
    rates = event_rates(ok, by=("planner",))
    pairs = set() if pairs is None else pairs
    checked = 0
    for el in elements:
        if "data-rate" in el:
            r = rates[(rates["planner"] == el["data-planner"]) & (rates["event"] == el["data-event"])].iloc[0]
            assert float(el["data-rate"]) == pytest.approx(r["rate"], rel=1e-12)
            assert float(el["data-miles"]) == pytest.approx(r["miles"], rel=1e-12)
            assert int(el["data-count"]) == r["count"]
            assert float(el["data-ci-low"]) == pytest.approx(r["ci_low"], rel=1e-9)
            assert float(el["data-ci-high"]) == pytest.approx(r["ci_high"], rel=1e-9)
            checked += 1
        if "data-change" in el:
            base, other, event = el["data-change-base"], el["data-change-other"], el["data-event"]
            a = rates[(rates["planner"] == base) & (rates["event"] == event)].iloc[0]
            b = rates[(rates["planner"] == other) & (rates["event"] == event)].iloc[0]
            want = change_rate(a["rate"], b["rate"])
            got = float(el["data-change"])
            assert (math.isnan(want) and math.isnan(got)) or got == pytest.approx(want, rel=1e-12)
            rr = rate_ratio(a["count"], a["miles"], b["count"], b["miles"])
            assert float(el["data-p-value"]) == pytest.approx(rr.p_value, rel=1e-12)
            assert el["data-significant"] == ("true" if rr.p_value < 0.05 else "false")
            if "data-change-low" in el:
                assert float(el["data-change-low"]) == pytest.approx(rr.ratio_low - 1, rel=1e-12)
                assert float(el["data-change-high"]) == pytest.approx(rr.ratio_high - 1, rel=1e-12)
            else:
                assert a["count"] + b["count"] == 0
            pairs.add((base, other))
            checked += 1
    return checked


def test_table_one_and_sections_from_synthetic_results(tmp_path):
    root = synthetic(tmp_path / "syn")
    path = write_report(root)
    doc = path.read_text()
    df = pd.read_parquet(root / "results.parquet")
    elements = parse(doc)
    pairs: set = set()
    n = check_table_one(elements, df, pairs)
    planners = df["planner"].nunique()
    n_pairs = planners * (planners - 1) // 2  # the all-pairs table
    assert len(pairs) == n_pairs
    # rates of every planner, one change-rate row in Table I (ml vs ml+fallback), the all-pairs table
    assert n == planners * len(EVENT_NAMES) + len(EVENT_NAMES) + n_pairs * len(EVENT_NAMES)
    # collisions: ml 8, ml+fallback 4 in the same miles; given 12, the count with the fallback is
    # Binomial(12, 1/2) under equal rates: p = 2 * P(K <= 4) = 2 * 794 / 4096 = 0.388 -> not significant
    cell = next(e for e in elements if e.get("data-change-base") == "ml" and e.get("data-change-other") == "ml+fallback"
                and e["data-event"] == "collision")
    assert float(cell["data-p-value"]) == pytest.approx(2 * 794 / 4096) and cell["data-significant"] == "false"
    passive = next(e for e in elements if e.get("data-change-base") == "ml"
                   and e.get("data-change-other") == "ml+fallback" and e["data-event"] == "passiveness")
    assert passive["data-significant"] == "true"  # 0 -> 12
    table = doc[doc.index("id='table-one'"):doc.index("</table>", doc.index("id='table-one'"))]
    assert table.count("n.s.</span>") == 3  # collisions, close calls, discomfort braking; not the 0 -> 0 one
    assert "(expert reference)" in doc and "+1 failed" in doc
    assert "data-causes='ml+fallback'" in doc and "collision_agent" in doc  # Fig. 6
    assert "data-fig3='collision'" in doc and "ade_1s" in doc  # Fig. 3 and the ADE table
    assert "sncosim run scenarios/x.toml --planner ml --model m5.pt --scene 3" in doc
    text = table_one_text(df)
    assert "change rate" in text and "expert (reference)" in text
    change_line = next(line for line in text.splitlines() if line.startswith("  change rate"))
    assert "-50.0% p=0.39 ns" in change_line and "p<0.001" in change_line
    assert change_line.count(" ns") == 3 and "[-89%, +87%]" in text


def test_report_without_checkpoints_skips_fig3(results_dir):
    doc = (results_dir / "report.html").read_text()
    assert "Table I" in doc and "data-fig3" not in doc
    assert "sncosim run" in doc and "--scene 1" in doc


@needs_chromium
def test_report_in_chromium_matches_results(results_dir, tmp_path):
    dom = chromium(tmp_path, results_dir / "report.html", "--dump-dom")
    assert "Table I" in dom
    df = pd.read_parquet(results_dir / "results.parquet")
    assert check_table_one(parse(dom), df) == 2 * len(EVENT_NAMES) + len(EVENT_NAMES)  # + the idm/expert pair
    links = re.findall(r"href=\"(report/scenes/[0-9a-f]+\.html)\"", dom)
    assert len(links) == len(df)
    png = tmp_path / "report.png"
    chromium(tmp_path, results_dir / "report.html", f"--screenshot={png}", "--window-size=1400,1000")
    assert png.is_file() and png.stat().st_size > 10_000


@needs_chromium
def test_scene_page_renders_in_chromium(results_dir, tmp_path):
    df = pd.read_parquet(results_dir / "results.parquet")
    row = df[df["planner"] == "idm"].iloc[0]
    page = results_dir / "report" / "scenes" / f"{row['cell']}.html"
    dom = chromium(tmp_path, page, "--dump-dom")
    trace = pd.read_parquet(results_dir / row["trace"])
    steps = int((trace["kind"] == "ego").sum())
    assert f'data-rendered="{steps}"' in dom  # the script ran to the end
    assert dom.count('class="ego"') == 1 and 'class="agent"' in dom
    assert dom.count("<polyline") > 10  # lanes from the map
    assert 'class="executed"' in dom and 'class="proposal"' in dom  # plans drawn
    scene = json.loads(re.search(r"const SCENE=(\{.*?\});</script>", page.read_text()).group(1))
    n_cross = len(scene["map"]["crosswalks"])
    assert dom.count('class="crosswalk"') == n_cross
    assert f"--planner idm --scene {int(row['scene'])}" in dom
    png = tmp_path / "scene.png"
    chromium(tmp_path, page, f"--screenshot={png}", "--window-size=1400,1000")
    assert png.is_file() and png.stat().st_size > 10_000


def test_moved_folder_re_reports_without_the_sources(results_dir, tmp_path):
    moved = tmp_path / "elsewhere" / "copy"
    shutil.copytree(results_dir, moved)
    for p in (moved / "report").rglob("*.html"):
        p.unlink()
    from sncosim.cli import main

    assert main(["report", str(moved)]) == 0
    df = pd.read_parquet(moved / "results.parquet")
    assert all(not Path(p).is_absolute() for p in df["trace"])
    assert len(list((moved / "report" / "scenes").glob("*.html"))) == len(df)
    assert str(results_dir) not in (moved / "report.html").read_text()
    manifest = json.loads((moved / "manifest.json").read_text())
    assert manifest["status"] == "complete"


def test_tables_are_plain_frames(tmp_path):
    from sncosim.report.tables import fallback_causes, fallback_rows, fallback_table, scenario_table

    df = pd.read_parquet(synthetic(tmp_path / "syn") / "results.parquet")
    sc = scenario_table(df)
    idm = sc[sc["planner"] == "idm"].iloc[0]
    assert idm["scenes"] == 11 and idm["errors"] == 1 and math.isnan(idm["fallback_mean"])
    ok = df[df["status"] == "ok"]
    assert sc["collision"].sum() == int(ok["collision"].sum())
    fb = fallback_rows(df)
    table = fallback_table(fb)
    assert list(table["planner"]) == ["ml+fallback"] and table["scenes"].iloc[0] == 24
    causes = fallback_causes(fb, "ml+fallback")
    assert causes[0][0] == "collision_agent" and dict(causes)["red_light"] == 2 * 24


def test_scene_data_stays_inside_the_results_folder(tmp_path):
    from sncosim.report.scene_data import inside

    root = tmp_path / "res"
    root.mkdir()
    assert inside(root, "traces/a.parquet") == (root / "traces" / "a.parquet").resolve()
    for rel in ("../outside.parquet", str(tmp_path / "abs.parquet"), "traces/../../x.parquet"):
        with pytest.raises(FileNotFoundError, match="outside the results folder"):
            inside(root, rel)


# ------------------------------------------------------------------ scene pages that scale


def page_frame() -> pd.DataFrame:
    """Results rows of 6 scenes x 2 planners: scene 1 has an ml collision, scene 4 an error row."""
    rows = []
    for i in range(6):
        for planner in ("ml", "ml+fallback"):
            rows.append({"scene_id": f"x/{i:03d}", "planner": planner, "cell": f"{i}{planner}",
                         "status": "error" if (i, planner) == (4, "ml") else "ok",
                         **{e: (e == "collision" and i == 1 and planner == "ml") for e in EVENT_NAMES}})
    return pd.DataFrame(rows)


def test_page_cells_are_the_events_and_a_deterministic_sample():
    from sncosim.report.tables import page_cells

    df = page_frame()
    assert page_cells(df, 0) == ["1ml"]  # only the cell with an event, not its scene's other planner
    two = page_cells(df, 2)
    assert "1ml" in two and "4ml" not in two and "1ml+fallback" not in two
    sampled = {c[0] for c in two if c != "1ml"}
    assert len(sampled) == 2 and all(f"{s}ml" in two or s == "4" for s in sampled)  # every planner of a scene
    assert all(f"{s}ml+fallback" in two for s in sampled)
    shuffled = df.sample(frac=1.0, random_state=3)
    assert set(page_cells(shuffled, 2)) == set(two)  # the sample depends on the scene ids, not the row order
    # the sample is drawn from scenes without any event: 1ml+fallback is on demand (`--scene x/001`)
    assert set(page_cells(df, 100)) == set(df.loc[df["status"] == "ok", "cell"]) - {"1ml+fallback"}


def test_report_reads_only_the_traces_of_the_pages_it_writes(results_dir, tmp_path):
    from sncosim.cli import main
    from sncosim.report.html import select_cells

    root = tmp_path / "copy"
    shutil.copytree(results_dir, root)
    shutil.rmtree(root / "report")
    df = pd.read_parquet(root / "results.parquet")
    hit = df.index[(df["planner"] == "idm") & (df["scene"] == 0)][0]
    for e in EVENT_NAMES:
        df[e] = False
    df.loc[hit, ["collision", "collision_time", "collision_detail"]] = [True, 7.5, "synthetic"]
    df.to_parquet(root / "results.parquet", index=False)
    event_cell = df.loc[hit, "cell"]
    others = [c for c in df["cell"] if c != event_cell]
    saved = {}
    for _, r in df[df["cell"] != event_cell].iterrows():  # traces the default report must not read
        path = root / r["trace"]
        saved[path] = path.read_bytes()
        path.write_bytes(b"not a parquet file")

    write_report(root, sample_scenes=0)
    assert sorted(p.name for p in (root / "report" / "scenes").glob("*.html")) == [f"{event_cell}.html"]
    doc = (root / "report.html").read_text()
    assert f"href='report/scenes/{event_cell}.html'" in doc
    assert all(f"--scene {c}</code>" in doc for c in others) and "sncosim report DIR --scene ID" in doc

    for path, data in saved.items():
        path.write_bytes(data)
    assert select_cells(df, ["s/001"]) == list(df.loc[df["scene"] == 1, "cell"])  # every planner of the scene
    assert main(["report", str(root), "--scene", "s/001"]) == 0
    assert main(["report", str(root), "--scene", others[0][:8]]) == 0  # a cell id prefix
    written = {p.stem for p in (root / "report" / "scenes").glob("*.html")}
    assert written == {event_cell, others[0], *df.loc[df["scene"] == 1, "cell"]}
    doc = (root / "report.html").read_text()
    assert all(f"href='report/scenes/{c}.html'" in doc for c in written)  # pages on disk stay linked
    assert main(["report", str(root), "--scene", "no/such"]) == 2
    assert main(["report", str(root), "--all-pages"]) == 0
    assert len(list((root / "report" / "scenes").glob("*.html"))) == len(df)


def test_ablation_planners_pair_with_their_base():
    from sncosim.report.tables import planner_order

    names = ["ml+fallback[no-legality]", "expert", "idm", "ml", "ml+fallback", "idm+fallback"]
    assert planner_order(names) == ["idm", "idm+fallback", "ml", "ml+fallback", "ml+fallback[no-legality]", "expert"]
