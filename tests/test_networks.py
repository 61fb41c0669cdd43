"""Networks (``networks/``), their recipe (``sncosim.networks``) and the scenario files (``scenarios/*.toml``)."""

from __future__ import annotations

import re
import subprocess
from dataclasses import replace
from pathlib import Path

import pytest

from sncosim import networks as nets

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib

sumolib = pytest.importorskip("sumolib")

REPO = Path(__file__).resolve().parent.parent
SCENARIOS = sorted((REPO / "scenarios").glob("*.toml"))
SCENARIO_KEYS = {
    "name",
    "description",
    "tags",
    "network",
    "additional_files",
    "route_files",
    "seeds",
    "warmup_s",
    "duration_s",
    "step_s",
    "begin_s",
    "ego",
}
EGO_KEYS = {"route", "via_junction"}
NET_NAMES = sorted(nets.NETWORKS)


def _load(path: Path) -> dict:
    with path.open("rb") as f:
        return tomllib.load(f)


def _rel(scn_path: Path, p: str) -> Path:
    return (scn_path.parent / p).resolve()


_NET_CACHE: dict[Path, object] = {}


def _net(path: Path):
    if path not in _NET_CACHE:
        _NET_CACHE[path] = sumolib.net.readNet(str(path))
    return _NET_CACHE[path]


def _signature(net_file: Path) -> dict[str, set]:
    """Everything that matters in a network, as comparable sets (not bytes: headers may differ)."""
    net = sumolib.net.readNet(str(net_file), withInternal=True, withPedestrianConnections=True, withPrograms=True)
    nodes = {(n.getID(), n.getType(), tuple(round(c, 2) for c in n.getCoord())) for n in net.getNodes()}
    edges = set()
    lanes = set()
    for e in net.getEdges(withInternal=True):
        edges.add((e.getID(), e.getFunction(), e.getFromNode().getID(), e.getToNode().getID(), e.getLaneNumber()))
        for ln in e.getLanes():
            shape = tuple((round(x, 2), round(y, 2)) for x, y in ln.getShape())
            lanes.add((ln.getID(), round(ln.getSpeed(), 2), round(ln.getWidth(), 2), frozenset(ln._allowed), shape))
    cons = set()
    for e in net.getEdges(withInternal=False):
        for tos in e.getOutgoing().values():
            for c in tos:
                cons.add(
                    (
                        c.getFrom().getID(),
                        c.getTo().getID(),
                        c.getFromLane().getIndex(),
                        c.getToLane().getIndex(),
                        c.getDirection(),
                        c.getState(),
                        c.getTLSID(),
                        c.getTLLinkIndex(),
                        c.getViaLaneID(),
                    )
                )
    tls = set()
    for t in net.getTrafficLights():
        for prog in t.getPrograms().values():
            phases = tuple((p.state, p.duration) for p in prog.getPhases())
            tls.add((t.getID(), prog._id, prog._type, prog._offset, phases))
    return {"nodes": nodes, "edges": edges, "lanes": lanes, "connections": cons, "tls": tls}


# --- networks and recipe ---------------------------------------------------------------------------------------


def test_recipes_and_shipped_files():
    assert set(NET_NAMES) >= {"intersection", "grid", "unsignalized", "arterial"}
    for name, recipe in nets.NETWORKS.items():
        assert recipe.name == name
        net_file = recipe.net_file()
        assert net_file == REPO / "networks" / name / f"{name}.net.xml"
        assert net_file.exists(), f"{net_file} missing: run sncosim.networks.build_all()"
        assert net_file.stat().st_size < 1_000_000
        rou = net_file.with_name(f"{name}.rou.xml")
        assert rou.exists() and rou.stat().st_size < 100_000
    with pytest.raises(nets.UnknownNetworkError):
        nets.build_all(names=["no-such-network"])


def test_rebuild_matches_shipped(tmp_path):
    built = nets.build_all(out_dir=tmp_path)
    assert [p.parent.name for p in built] == list(nets.NETWORKS)
    for path in built:
        name = path.parent.name
        assert path == tmp_path / name / f"{name}.net.xml"
        shipped = nets.NETWORKS[name].net_file()
        got, want = _signature(path), _signature(shipped)
        for key in want:
            assert got[key] == want[key], f"{name}: {key} differ between the recipe's build and the shipped file"
        # the recipe replaces netconvert's dated header, so the build is byte-identical with the same SUMO version
        text = path.read_text(encoding="utf-8")
        assert "generated on" not in text and "sncosim.networks" in text


def test_build_is_deterministic(tmp_path):
    a = nets.build_all(out_dir=tmp_path / "a", names=["intersection", "unsignalized"])
    b = nets.build_all(out_dir=tmp_path / "b", names=["intersection", "unsignalized"])
    for pa, pb in zip(a, b):
        assert pa.read_bytes() == pb.read_bytes()


def test_intersection_layout():
    net = _net(nets.NETWORKS["intersection"].net_file())
    c = net.getNode("C")
    assert c.getType() == "traffic_light"
    for arm in "NESW":
        e_in = net.getEdge(f"{arm}_in")
        assert 150 <= e_in.getLength() <= 200 and abs(e_in.getSpeed() - 13.89) < 1e-6
        assert e_in.getLane(0).allows("pedestrian") and not e_in.getLane(0).allows("passenger")
        car_lanes = [ln for ln in e_in.getLanes() if ln.allows("passenger")]
        assert len(car_lanes) >= 2
        dirs = {ln.getIndex(): {c.getDirection() for c in ln.getOutgoing()} for ln in car_lanes}
        assert dirs[max(dirs)] == {"l"}, f"{arm}_in: leftmost lane must be a dedicated left-turn lane"
        assert any({"s", "r"} <= d for d in dirs.values())
    full = sumolib.net.readNet(str(nets.NETWORKS["intersection"].net_file()), withInternal=True, withPrograms=True)
    crossings = [e for e in full.getEdges(withInternal=True) if e.getFunction() == "crossing"]
    assert len(crossings) == 4
    # pedestrian phases: every crossing link of tls C gets green in some phase; there is a protected-left phase
    (tls,) = full.getTrafficLights()
    ped_links = {i for _, lane_out, i in tls.getConnections() if lane_out.getEdge().getFunction() == "crossing"}
    dirs: dict[int, str] = {}
    for lane_in, lane_out, i in tls.getConnections():
        if i in ped_links:
            continue
        for c in lane_in.getOutgoing():
            if c.getToLane() == lane_out:
                dirs[i] = c.getDirection()
    assert len(ped_links) == 4 and len(dirs) == 16
    phases = [p.state for p in tls.getPrograms()["0"].getPhases()]
    for idx in ped_links:
        assert any(s[idx] == "G" for s in phases), f"crossing link {idx} never green"
    lefts = [i for i, d in dirs.items() if d == "l"]
    straights = [i for i, d in dirs.items() if d == "s"]
    protected_left = [s for s in phases if any(s[i] == "G" for i in lefts) and all(s[i] in "ry" for i in straights)]
    assert protected_left


def test_unsignalized_junction_types():
    net = _net(nets.NETWORKS["unsignalized"].net_file())
    want = {
        "J_priority": "priority",
        "J_stop": "priority_stop",
        "J_rbl": "right_before_left",
        "J_allway": "allway_stop",
    }
    for jid, jtype in want.items():
        assert net.getNode(jid).getType() == jtype
        assert len(net.getNode(jid).getIncoming()) == 4
    assert not net.getTrafficLights()


@pytest.mark.parametrize("name,n_tls", [("grid", 9), ("arterial", 3)])
def test_signalized_counts(name, n_tls):
    net = _net(nets.NETWORKS[name].net_file())
    assert len(net.getTrafficLights()) == n_tls
    assert all(n.getType() in ("traffic_light", "dead_end", "priority") for n in net.getNodes())


def test_no_turnarounds():
    for name in NET_NAMES:
        net = _net(nets.NETWORKS[name].net_file())
        for e in net.getEdges():
            for tos in e.getOutgoing().values():
                assert all(c.getDirection() != "t" for c in tos), f"{name}: turnaround at {e.getID()}"


def test_demand_flows_are_probabilistic():
    for name in NET_NAMES:
        text = (REPO / "networks" / name / f"{name}.rou.xml").read_text()
        for vt in ("car", "bus", "truck", "bike"):
            assert f'<vType id="{vt}"' in text, f"{name}: vType {vt} missing"
        assert re.search(r'<vType id="car"[^>]*tau="1.5"', text)
        flows = re.findall(r"<flow [^>]*>", text)
        assert len(flows) >= 8
        assert all("probability=" in f for f in flows)
    assert "<personFlow" in (REPO / "networks/intersection/intersection.rou.xml").read_text()


# --- scenario files ----------------------------------------------------------------------------------------------


def test_scenario_files_present():
    names = {p.stem for p in SCENARIOS}
    assert names >= set(NET_NAMES) | {"bologna"}


@pytest.mark.parametrize("scn_path", SCENARIOS, ids=lambda p: p.stem)
def test_scenario_schema(scn_path):
    scn = _load(scn_path)
    assert set(scn) <= SCENARIO_KEYS, f"unknown keys {set(scn) - SCENARIO_KEYS}"
    assert scn["name"] == scn_path.stem
    assert _rel(scn_path, scn["network"]).is_file()
    for p in scn.get("additional_files", []) + scn["route_files"]:
        assert _rel(scn_path, p).is_file(), p
    assert scn["seeds"] and all(isinstance(s, int) for s in scn["seeds"])
    assert scn["warmup_s"] >= 0 and scn["duration_s"] > 0 and scn["step_s"] == 0.1
    assert set(scn.get("tags", [])) <= {"signalized", "unsignalized", "real", "stress"}
    assert 2 <= len(scn["ego"]) <= 4
    for ego in scn["ego"]:
        assert set(ego) <= EGO_KEYS and len(set(ego) & EGO_KEYS) == 1


@pytest.mark.parametrize("scn_path", SCENARIOS, ids=lambda p: p.stem)
def test_ego_routes_connected(scn_path):
    scn = _load(scn_path)
    net = _net(_rel(scn_path, scn["network"]))
    for ego in scn["ego"]:
        if "via_junction" in ego:
            assert net.hasNode(ego["via_junction"])
            continue
        route = ego["route"]
        assert len(route) >= 2
        length = 0.0
        for a, b in zip(route, route[1:]):
            ea, eb = net.getEdge(a), net.getEdge(b)
            assert ea.allows("passenger") and eb.allows("passenger")
            cons = ea.getOutgoing().get(eb, [])
            usable = [c for c in cons if c.getFromLane().allows("passenger") and c.getToLane().allows("passenger")]
            assert usable, f"{scn_path.stem}: {a} -> {b} not connected for passenger cars"
            assert all(c.getDirection() != "t" for c in usable), f"{scn_path.stem}: turnaround {a} -> {b}"
            length += ea.getLength()
        length += net.getEdge(route[-1]).getLength()
        assert length >= 340.0, f"{scn_path.stem}: ego route {route} is only {length:.0f} m"


@pytest.mark.parametrize("scn_path", SCENARIOS, ids=lambda p: p.stem)
def test_scenario_runs_in_sumo(scn_path, tmp_path):
    """Network + additionals + demand run 120 s in the sumo binary, with every ego route driven by a SUMO car."""
    scn = _load(scn_path)
    egos = tmp_path / "egos.rou.xml"
    lines = ["<routes>", '    <vType id="ego_check" vClass="passenger"/>']
    for i, ego in enumerate(e for e in scn["ego"] if "route" in e):
        lines.append(
            f'    <vehicle id="ego{i}" type="ego_check" depart="{scn.get("begin_s", 0.0) + 5 + i}" '
            f'departLane="best"><route edges="{" ".join(ego["route"])}"/></vehicle>'
        )
    egos.write_text("\n".join([*lines, "</routes>"]) + "\n")
    begin = float(scn.get("begin_s", 0.0))
    routes = [str(_rel(scn_path, p)) for p in scn["route_files"]] + [str(egos)]
    cmd = [
        str(nets.sumo_tool("sumo")),
        "-n",
        str(_rel(scn_path, scn["network"])),
        "-r",
        ",".join(routes),
        "--begin",
        str(begin),
        "--end",
        str(begin + 120),
        "--step-length",
        str(scn["step_s"]),
        "--no-step-log",
        "--time-to-teleport",
        "-1",
        "--collision.action",
        "warn",
        "--duration-log.statistics",
        "--seed",
        str(scn["seeds"][0]),
        "--tripinfo-output",
        str(tmp_path / "trips.xml"),
    ]
    adds = [str(_rel(scn_path, p)) for p in scn.get("additional_files", [])]
    if adds:
        cmd += ["-a", ",".join(adds)]
    proc = subprocess.run(cmd, env=nets.sumo_env(), capture_output=True, text=True, timeout=60, check=False)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out[-3000:]
    assert "Error" not in out, out[-3000:]
    inserted = int(re.search(r"Inserted: (\d+)", out).group(1))
    running = int(re.search(r"Running: (\d+)", out).group(1))
    assert inserted >= 50 and running >= 15, out[-2000:]
    assert not re.search(r"Teleports: [1-9]", out), out[-2000:]


# ------------------------------------------------------------------ generated networks


def test_generate_rejects_out_of_range_specs():
    for bad in ({"kind": "hex"}, {"lanes": 4}, {"speed": 30.0}, {"junctions": "rbl"}, {"name": "a/b"}):
        with pytest.raises(ValueError):
            nets.GeneratedSpec(**{"name": "x", **bad})


def test_generate_builds_network_demand_and_a_scenario_the_expert_drives_cleanly(tmp_path):
    from sncosim.metrics.registry import score_events
    from sncosim.runner.episode import run_expert
    from sncosim.scenario import load_scenes

    spec = nets.GeneratedSpec(name="g", kind="grid", lanes=1, speed=16.0, junctions="priority", seed=5, period=3.0)
    scenario = nets.generate(spec, tmp_path)
    net = sumolib.net.readNet(str(tmp_path / "g" / "g.net.xml"), withInternal=True, withPedestrianConnections=True)
    edges = net.getEdges(withInternal=True)
    car_edges = [e for e in edges if e.getFunction() == "" and e.allows("passenger")]
    assert car_edges and all(e.getSpeed() == pytest.approx(16.0) for e in car_edges)
    # 1 car lane + a sidewalk per edge; crossings guessed
    assert all(sum(ln.allows("passenger") for ln in e.getLanes()) == 1 for e in car_edges)
    assert all(any(ln.allows("pedestrian") and not ln.allows("passenger") for ln in e.getLanes()) for e in car_edges)
    assert any(e.getFunction() == "crossing" for e in edges)
    assert (tmp_path / "g" / "g.rou.xml").read_text().count("<vehicle ") > 50
    scenes = load_scenes(scenario)
    assert len(scenes) == 2 * nets.EGO_DEMAND_ROUTES
    sc = replace(scenes[0], duration_s=12.0)
    res = score_events(run_expert(sc).log)
    for e in ("collision", "collision_agent", "collision_static", "collision_kerb", "off_route"):
        assert not res[e].fired, res[e].detail
