"""``sncosim networks import-osm``: an OpenStreetMap extract -> a SUMO network, demand and a scenario.

Two netconvert passes (a single pass that combines import, class filtering and isolated-edge
removal has aborted with "Index out of range in bracket operator of PositionVector" on Monaco;
/work/shared/networks/README.md):
1. import with signal and junction guessing (``IMPORT_OPTIONS``): guessed signals and joined
   signal clusters, joined junctions, ramps, roundabouts, simplified geometry, guessed sidewalks,
   crossings and walking areas, static signal programs; only edges cars may use are kept;
2. clean-up of the imported network (``CLEANUP_OPTIONS``): only its largest connected component,
   no isolated edges.
Demand: SUMO's randomTrips.py, as ``sncosim networks generate`` (``networks.random_trips_command``).
The scenario file routes egos through the busiest signalized junctions.

Bad input (a missing file, no XML, no ``<osm>`` root, nothing drivable, netconvert refusing it)
is a ConfigError naming the file (one line, exit code 2).
"""

from __future__ import annotations

import math
import re
import subprocess
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sncosim.config import ConfigError

__all__ = ["CLEANUP_OPTIONS", "DEFAULT_SPEEDS", "IMPORT_OPTIONS", "SPEED_TYPEMAPS", "OsmImport", "import_osm",
           "register_import_osm", "round_corners"]

IMPORT_OPTIONS = (
    "--tls.guess", "--tls.guess-signals", "--tls.join", "--junctions.join", "--ramps.guess", "--roundabouts.guess",
    "--geometry.remove", "--sidewalks.guess", "--crossings.guess", "--walkingareas",
    "--keep-edges.by-vclass", "passenger",
    "--tls.default-type", "static",  # programs sncosim.stress can time offline
    "--no-turnarounds", "--default.junctions.radius", "8",  # as the shipped recipes (sncosim.networks._COMMON)
    "--output.street-names",
)  # fmt: skip
CLEANUP_OPTIONS = ("--keep-edges.components", "1", "--remove-edges.isolated")
# Speeds of ways without a maxspeed tag, by SUMO's type maps (``SUMO_HOME/data/typemap``; a tag always
# wins). netconvert's built-in defaults are rural (highway.secondary 27.8 m/s, tertiary 22.2): on
# Monaco's streets that handed stress egos over at 27 m/s 0.8 s before a bend they could not take at any
# braking (session 27; Monaco's limit is 50 km/h). "urban" lays SUMO's osmNetconvertUrbanDe over them
# (primary to tertiary 13.9 m/s), the speeds of a city extract; "rural" keeps netconvert's defaults.
SPEED_TYPEMAPS = {"urban": ("osmNetconvert.typ.xml", "osmNetconvertUrbanDe.typ.xml"), "rural": ()}
DEFAULT_SPEEDS = "urban"
# Corner rounding (s27): OpenStreetMap draws a bend as a few nodes, and netconvert keeps them as kinks
# of the lane centre line. A 4.8 m car on a 3.2 m lane has about 0.1 m to spare through a 17° kink at
# any speed (Monaco's edge 1481: the base planners, both +fallback stacks and every lane-centre
# candidate touched the kerb there), where the street it stands for is a smooth bend. Before netconvert
# every interior node of a highway way that no other way shares, without tags beyond IGNORED_NODE_TAGS,
# whose heading change is at least CORNER_MIN_DEG, becomes a quadratic Bézier between the points
# CORNER_RADIUS_M x tan(turn / 2) before and after it (at most CORNER_MAX_SHARE of either segment), one
# node per CORNER_STEP_DEG of turn. Junction nodes (shared by two ways), way ends and tagged nodes
# (signals, crossings, stops) stay as they are.
CORNER_RADIUS_M = 50.0  # m: the arc's radius where the segments are long enough (13.9 m/s at 3.9 m/s²)
CORNER_MIN_DEG = 2.0  # deg: smaller heading changes stay kinks
CORNER_STEP_DEG = 3.0  # deg of turn per node of the rounded corner
CORNER_MAX_SHARE = 0.4  # of each adjacent segment at most: two rounded corners never overlap
IGNORED_NODE_TAGS = frozenset({"ele", "created_by", "source", "note", "fixme", "FIXME"})
_EARTH_M_PER_DEG = 111_195.0  # m per degree of latitude (spherical Earth, R = 6,371 km)
EGO_ENTRIES = 4  # via_junction entries written into the scenario
DEFAULT_PERIOD_S = 3.0  # s between generated trips
DEFAULT_END_S = 1200.0  # s of generated demand (covers a warm-up plus a signal cycle plus a scene)
_HEADER_RE = re.compile(r"<!-- generated on .*?-->", re.DOTALL)


@dataclass(frozen=True)
class OsmImport:
    """What an import wrote: the network, its demand and a scenario file."""

    net: Path
    routes: Path
    scenario: Path
    signals: int  # signal-controlled junctions of the network


def _check_osm(osm: Path) -> None:
    if not osm.is_file():
        raise ConfigError(f"{osm}: no such OpenStreetMap file")
    root = None
    try:  # the whole file: a truncated download is refused here, not deep inside netconvert
        for event, el in ET.iterparse(str(osm), events=("start", "end")):
            if root is None:
                root = el.tag
                if root != "osm":
                    raise ConfigError(f"{osm}: not an OpenStreetMap XML file (root element <{root}>, expected <osm>)")
            elif event == "end" and el.tag in ("node", "way", "relation"):
                el.clear()
    except ET.ParseError as e:
        raise ConfigError(f"{osm}: not an OpenStreetMap XML file ({e})") from None


def _netconvert(cmd: list[str], osm: Path, what: str) -> None:
    from sncosim.networks import sumo_env  # noqa: PLC0415

    proc = subprocess.run(cmd, env=sumo_env(), capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        errors = [ln for ln in (proc.stderr + proc.stdout).splitlines() if ln.startswith("Error")]
        first = errors[0] if errors else (proc.stderr.strip().splitlines() or [f"rc={proc.returncode}"])[-1]
        raise ConfigError(f"{osm}: netconvert could not {what}: {first[:300]}")


def import_osm(osm: str | Path, out_dir: str | Path, *, name: str | None = None, seed: int = 1,
               period: float = DEFAULT_PERIOD_S, end_s: float = DEFAULT_END_S,
               speeds: str = DEFAULT_SPEEDS, corner_radius_m: float = CORNER_RADIUS_M) -> OsmImport:
    """Import ``osm`` into ``<out_dir>/<name>.net.xml`` + ``<name>.rou.xml`` + ``<name>.toml``
    (``name`` defaults to the file's stem; ``speeds``: a key of SPEED_TYPEMAPS; ``corner_radius_m``:
    round_corners' radius, 0 for the ways as drawn). Deterministic:
    netconvert's dated header comment is replaced by a fixed one."""
    from sncosim.networks import random_trips_command, run_tool, sumo_tool  # noqa: PLC0415

    osm = Path(osm)
    if speeds not in SPEED_TYPEMAPS:
        raise ConfigError(f"import-osm: speeds {speeds!r}: one of {', '.join(SPEED_TYPEMAPS)}")
    _check_osm(osm)
    typemaps = SPEED_TYPEMAPS[speeds]
    type_options = ("--type-files", ",".join(str(_typemap(t)) for t in typemaps)) if typemaps else ()
    name = name or osm.name.split(".")[0]
    if not re.fullmatch(r"[A-Za-z0-9_-]+", name):
        raise ConfigError(f"import-osm: name {name!r}: letters, digits, '_' and '-' only")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    net = out / f"{name}.net.xml"
    first = out / f"{name}.pass1.net.xml"
    rounded_osm = out / f"{name}.rounded.osm"
    if corner_radius_m < 0 or not math.isfinite(corner_radius_m):
        raise ConfigError(f"import-osm: corner radius {corner_radius_m!r}: a finite number of metres >= 0")
    try:
        source = osm
        if corner_radius_m > 0:
            tree = ET.parse(str(osm))
            round_corners(tree.getroot(), corner_radius_m)
            tree.write(str(rounded_osm), encoding="utf-8", xml_declaration=True)
            source = rounded_osm
        _netconvert([str(sumo_tool("netconvert")), "--osm-files", str(source), *IMPORT_OPTIONS, *type_options,
                     "-o", str(first)], osm, "import it")
        _netconvert([str(sumo_tool("netconvert")), "-s", str(first), *CLEANUP_OPTIONS, "-o", str(net)], osm,
                    "clean up the imported network")
    finally:
        first.unlink(missing_ok=True)
        rounded_osm.unlink(missing_ok=True)
    named_types = ("--type-files", ",".join(typemaps)) if typemaps else ()  # file names: the same on every machine
    opts = " ".join(o.lstrip("-") for o in (*IMPORT_OPTIONS, *named_types, "then", *CLEANUP_OPTIONS))
    corners = f"corners rounded to {corner_radius_m:g} m, then " if corner_radius_m > 0 else ""
    header = f"<!-- generated by sncosim networks import-osm from {osm.name}: {corners}netconvert {opts} -->"
    text = _HEADER_RE.sub(header, net.read_text(encoding="utf-8"), count=1)
    net.write_text(text, encoding="utf-8", newline="\n")
    junctions, signals = _signal_junctions(net, osm)
    routes = out / f"{name}.rou.xml"
    trips = out / f"{name}.trips.xml"
    try:
        run_tool(random_trips_command(net, trips, routes, seed=seed, period=period, end_s=end_s), "randomTrips.py")
    except RuntimeError as e:
        raise ConfigError(f"{osm}: randomTrips.py found no car trips on the imported network "
                          f"({str(e).splitlines()[-1][:200]})") from None
    finally:
        trips.unlink(missing_ok=True)
        out.joinpath(f"{name}.rou.alt.xml").unlink(missing_ok=True)
    fixed = (f"<!-- generated by sncosim networks import-osm: randomTrips.py seed {seed} period {period:g} s "
             f"end {end_s:g} s on {net.name} -->")
    text = _HEADER_RE.sub("", routes.read_text(encoding="utf-8"))  # dated comments with absolute paths
    routes.write_text(text.replace("?>", "?>\n" + fixed, 1), encoding="utf-8", newline="\n")
    scenario = out / f"{name}.toml"
    lines = [f'name = "{name}"',
             f'description = "Imported from OpenStreetMap ({osm.name}) by sncosim networks import-osm; demand '
             f'randomTrips.py seed {seed} period {period:g} s."',
             'tags = ["signalized", "osm"]', f'network = "{net.name}"', "additional_files = []",
             f'route_files = ["{routes.name}"]', "seeds = [1, 2]", "warmup_s = 120.0", "duration_s = 25.0",
             "step_s = 0.1", "begin_s = 0.0", ""]
    for j in junctions[:EGO_ENTRIES]:
        lines += ["[[ego]]", f'via_junction = "{j}"', ""]
    scenario.write_text("\n".join(lines), encoding="utf-8")
    return OsmImport(net=net, routes=routes, scenario=scenario, signals=signals)


def _typemap(name: str) -> Path:
    """SUMO's type map ``name`` (SUMO_HOME/data/typemap)."""
    from sncosim.sumo.session import sumo_home  # noqa: PLC0415

    return sumo_home() / "data" / "typemap" / name


def _signal_junctions(net: Path, osm: Path) -> tuple[list[str], int]:
    """(junctions to route egos through: signalized ones by incoming car edges, else the busiest;
    number of signalized junctions). ConfigError when nothing is drivable."""
    from sncosim.stress.junctions import signalized_junctions  # noqa: PLC0415
    from sncosim.sumo.network import load_roadmap  # noqa: PLC0415

    rm = load_roadmap(str(net))
    count: dict[str, int] = {}
    for edge, node in rm.edge_to_node.items():
        if any(rm.lanes[lid].allows_car for lid in rm.edge_lanes.get(edge, ())):
            count[node] = count.get(node, 0) + 1
    if not count:
        raise ConfigError(f"{osm}: no road that cars may use")
    signals = signalized_junctions(rm)
    pool = [j for j in signals if count.get(j, 0) >= 2] or [j for j, c in count.items() if c >= 2]
    return sorted(pool, key=lambda j: (-count.get(j, 0), j)), len(signals)


def cmd_import_osm(args) -> int:
    """``sncosim networks import-osm``: prints the written files."""
    r = import_osm(args.osm, args.out, name=args.name, seed=args.seed, period=args.period, end_s=args.end,
                   speeds=args.speeds, corner_radius_m=args.corner_radius)
    print(r.net)
    print(r.routes)
    print(r.scenario)
    print(f"{r.signals} signalized junctions", flush=True)
    return 0


def register_import_osm(nsub) -> None:
    """Add ``import-osm`` to the ``sncosim networks`` subcommands."""
    from sncosim.config import positive_seconds  # noqa: PLC0415

    g = nsub.add_parser("import-osm", help="an OpenStreetMap extract -> SUMO network, randomTrips demand, scenario")
    g.add_argument("osm", help="OpenStreetMap XML file (.osm)")
    g.add_argument("--out", required=True, help="folder for <name>.net.xml, <name>.rou.xml and <name>.toml")
    g.add_argument("--name", default=None, help="file names (default: the OSM file's stem)")
    g.add_argument("--seed", type=int, default=1, help="randomTrips seed")
    g.add_argument("--period", type=positive_seconds, default=DEFAULT_PERIOD_S, help="s between generated trips")
    g.add_argument("--end", type=positive_seconds, default=DEFAULT_END_S, help="s of generated demand")
    g.add_argument("--speeds", choices=sorted(SPEED_TYPEMAPS), default=DEFAULT_SPEEDS,
                   help="speeds of ways without a maxspeed tag: urban (SUMO's osmNetconvertUrbanDe, 13.9 m/s "
                        "up to primary roads; default) or rural (netconvert's defaults)")
    g.add_argument("--corner-radius", type=float, default=CORNER_RADIUS_M,
                   help=f"m: round the kinks of the OpenStreetMap ways to this radius before netconvert "
                        f"(default {CORNER_RADIUS_M:g}; 0 keeps them as drawn)")
    g.set_defaults(func=cmd_import_osm)


def round_corners(root: ET.Element, radius_m: float = CORNER_RADIUS_M) -> int:
    """Round the kinks of the highway ways of an OpenStreetMap tree in place (see CORNER_RADIUS_M);
    returns the number of corners rounded. New nodes get ids above every id in the file."""
    nodes = {n.get("id"): n for n in root.iter("node")}
    if radius_m <= 0.0 or not nodes:
        return 0
    uses: dict[str, int] = {}
    for nd in root.iter("nd"):
        uses[nd.get("ref")] = uses.get(nd.get("ref"), 0) + 1
    lat0 = math.radians(sum(float(n.get("lat")) for n in nodes.values()) / len(nodes))
    kx, ky = _EARTH_M_PER_DEG * math.cos(lat0), _EARTH_M_PER_DEG  # m per degree of longitude, latitude

    def xy(node_id: str) -> np.ndarray:
        n = nodes[node_id]
        return np.array([float(n.get("lon")) * kx, float(n.get("lat")) * ky])

    def movable(node_id: str) -> bool:
        tags = {t.get("k") for t in nodes[node_id].iter("tag")}
        return uses.get(node_id, 0) == 1 and not tags - IGNORED_NODE_TAGS

    next_id = max(int(i) for i in nodes) + 1
    new_nodes: list[ET.Element] = []
    rounded = 0
    for way in root.iter("way"):
        if not any(t.get("k") == "highway" for t in way.iter("tag")):
            continue
        nds = way.findall("nd")
        refs = [nd.get("ref") for nd in nds]
        if len(refs) < 3 or any(r not in nodes for r in refs):
            continue
        pts = [xy(r) for r in refs]
        out = [refs[0]]
        for i in range(1, len(refs) - 1):
            a, v, b = pts[i - 1], pts[i], pts[i + 1]
            la, lb = float(np.hypot(*(v - a))), float(np.hypot(*(b - v)))
            if not movable(refs[i]) or la < 1e-6 or lb < 1e-6:
                out.append(refs[i])
                continue
            u1, u2 = (v - a) / la, (b - v) / lb
            turn = math.atan2(u1[0] * u2[1] - u1[1] * u2[0], float(u1 @ u2))
            if abs(math.degrees(turn)) < CORNER_MIN_DEG:
                out.append(refs[i])
                continue
            reach = min(radius_m * math.tan(abs(turn) / 2.0), CORNER_MAX_SHARE * la, CORNER_MAX_SHARE * lb)
            p1, p2 = v - u1 * reach, v + u2 * reach
            k = max(2, math.ceil(abs(math.degrees(turn)) / CORNER_STEP_DEG))
            for t in np.linspace(0.0, 1.0, k + 1):
                q = (1 - t) ** 2 * p1 + 2 * t * (1 - t) * v + t**2 * p2
                el = ET.Element("node", {"id": str(next_id), "lat": f"{q[1] / ky:.7f}", "lon": f"{q[0] / kx:.7f}",
                                         "version": "1"})
                new_nodes.append(el)
                out.append(str(next_id))
                next_id += 1
            rounded += 1
        out.append(refs[-1])
        if len(out) != len(refs):
            first = list(way).index(nds[0])
            for nd in nds:
                way.remove(nd)
            for j, r in enumerate(out):
                way.insert(first + j, ET.Element("nd", {"ref": r}))
    if new_nodes:  # after the last node (OpenStreetMap order: nodes, then ways)
        children = list(root)
        last = max(j for j, el in enumerate(children) if el.tag == "node")
        for j, el in enumerate(new_nodes):
            root.insert(last + 1 + j, el)
    return rounded
