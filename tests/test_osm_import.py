"""`sncosim networks import-osm`: a hand-written OpenStreetMap file and the vendored Monaco cut
(rebuilt byte for byte), stress scenes generated on the import, bad input as one line (exit 2)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sncosim.cli import main
from sncosim.config import ConfigError
from sncosim.osm import import_osm
from sncosim.scenario import load_scenes
from sncosim.stress.generate import generate_stress, resolve_inputs

REPO = Path(__file__).resolve().parent.parent
MONACO = REPO / "networks" / "monaco"


def _osm_cross(path: Path, untagged: tuple[int, ...] = ()) -> Path:
    """A plus-shaped town: two 2-way residential streets (~600 m each) crossing at a node tagged
    traffic_signals, with side streets at their ends (lon/lat near 0, 0); every way is tagged
    maxspeed 50 but those of ``untagged`` (100-103)."""
    nodes, ways = [], []
    step = 0.0009  # deg, ~100 m
    ids = {}

    def node(i: int, j: int, tags: dict | None = None) -> int:
        key = (i, j)
        if key not in ids:
            ids[key] = len(ids) + 1
            tag = "".join(f'<tag k="{k}" v="{v}"/>' for k, v in (tags or {}).items())
            nodes.append(f'<node id="{ids[key]}" lat="{j * step:.7f}" lon="{i * step:.7f}" version="1">{tag}</node>')
        return ids[key]

    node(0, 0, {"highway": "traffic_signals"})
    node(3, 3, {"highway": "traffic_signals"})

    def way(wid: int, pts: list[tuple[int, int]], kind: str = "secondary") -> None:
        refs = "".join(f'<nd ref="{node(*p)}"/>' for p in pts)
        speed = "" if wid in untagged else '<tag k="maxspeed" v="50"/>'
        ways.append(f'<way id="{wid}" version="1">{refs}<tag k="highway" v="{kind}"/>{speed}</way>')

    way(100, [(x, 0) for x in range(-3, 7)])
    way(101, [(0, y) for y in range(-3, 7)])
    way(102, [(3, y) for y in range(-3, 7)])
    way(103, [(x, 3) for x in range(-3, 7)])
    path.write_text('<?xml version="1.0" encoding="UTF-8"?>\n<osm version="0.6">\n' + "\n".join(nodes + ways)
                    + "\n</osm>\n")
    return path


def test_import_a_handwritten_osm_and_generate(tmp_path):
    osm = _osm_cross(tmp_path / "town.osm")
    r = import_osm(osm, tmp_path / "net", seed=3, period=4.0, end_s=400.0)
    assert r.net.is_file() and r.routes.is_file() and r.signals >= 2
    assert len(load_scenes(r.scenario)) >= 2
    path, n = generate_stress(resolve_inputs(r.net), tmp_path / "town_stress.toml", seeds=(1,),
                              adversaries=("red_light_runner",), intensities=(0.7,))
    scenes = load_scenes(path)
    assert n == len(scenes) >= 8 and all(s.adversaries[0].kind == "red_light_runner" for s in scenes)


@pytest.mark.parametrize("speeds, untagged_mps", [("urban", 13.89), ("rural", 27.78)])
def test_a_way_without_maxspeed_gets_the_speed_of_its_kind(tmp_path, speeds, untagged_mps):
    """s27: netconvert's own defaults are rural (a secondary street 27.8 m/s): Monaco's stress egos came
    at 27 m/s into bends. The default (urban) gives a city's 13.9 m/s; a maxspeed tag wins in both."""
    import sumolib

    osm = _osm_cross(tmp_path / "town.osm", untagged=(100,))
    r = import_osm(osm, tmp_path / "net", end_s=200.0, speeds=speeds)
    net = sumolib.net.readNet(str(r.net))
    by_way = {}
    for edge in net.getEdges():
        by_way.setdefault(edge.getID().lstrip("-").split("#")[0], set()).add(round(edge.getSpeed(), 2))
    assert by_way["100"] == {untagged_mps}
    assert by_way["101"] == {13.89}  # maxspeed 50 km/h


def test_an_unknown_speed_map_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="speeds 'fast'"):
        import_osm(_osm_cross(tmp_path / "town.osm"), tmp_path / "net", speeds="fast")


def test_vendored_monaco_rebuilds_identically(tmp_path):
    r = import_osm(MONACO / "monaco.osm", tmp_path)
    assert r.signals == 5
    assert r.net.read_bytes() == (MONACO / "monaco.net.xml").read_bytes()
    assert r.routes.read_bytes() == (MONACO / "monaco.rou.xml").read_bytes()
    assert (MONACO / "monaco.osm").stat().st_size < 1_000_000
    path, n = generate_stress(resolve_inputs(r.net), tmp_path / "mc.toml", max_scenes=40)
    assert n == len(load_scenes(path)) == 40


@pytest.mark.parametrize("content, message", [
    (None, "no such OpenStreetMap file"),
    ("not xml at all", "not an OpenStreetMap XML file"),
    ('<?xml version="1.0"?><net version="1.20"/>', "expected <osm>"),
    ('<?xml version="1.0"?><osm version="0.6"><node id="1" lat="0" lon="0"/></osm>', "netconvert could not"),
    ('<?xml version="1.0"?><osm version="0.6"><node id="1" lat="0" lon="0"', "not an OpenStreetMap XML file"),
])
def test_bad_osm_is_one_line(tmp_path, capsys, content, message):
    f = tmp_path / "bad.osm"
    if content is not None:
        f.write_text(content)
    with pytest.raises(ConfigError, match=message):
        import_osm(f, tmp_path / "out")
    assert main(["networks", "import-osm", str(f), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"sncosim: error: {f}") and "\n" not in err and message in err


def _way_tree(points, shared=(), tagged=()):
    """An <osm> tree with one highway way through ``points`` (x, y in m near lat/lon 0) and, for each
    index of ``shared``, a second way ending at that node; ``tagged`` nodes carry a traffic signal."""
    import xml.etree.ElementTree as ET

    deg = 1.0 / 111_195.0
    root = ET.Element("osm", {"version": "0.6"})
    for i, (x, y) in enumerate(points):
        n = ET.SubElement(root, "node", {"id": str(i + 1), "lat": f"{y * deg:.9f}", "lon": f"{x * deg:.9f}"})
        ET.SubElement(n, "tag", {"k": "ele", "v": "10"})
        if i in tagged:
            ET.SubElement(n, "tag", {"k": "highway", "v": "traffic_signals"})
    ET.SubElement(root, "node", {"id": "100", "lat": "0.001", "lon": "0.001"})
    way = ET.SubElement(root, "way", {"id": "1"})
    for i in range(len(points)):
        ET.SubElement(way, "nd", {"ref": str(i + 1)})
    ET.SubElement(way, "tag", {"k": "highway", "v": "secondary"})
    for j, i in enumerate(shared):
        side = ET.SubElement(root, "way", {"id": str(10 + j)})
        ET.SubElement(side, "nd", {"ref": str(i + 1)})
        ET.SubElement(side, "nd", {"ref": "100"})
        ET.SubElement(side, "tag", {"k": "highway", "v": "residential"})
    return root


def _way_xy(root):
    nodes = {n.get("id"): (float(n.get("lon")) * 111_195.0, float(n.get("lat")) * 111_195.0) for n in root.iter("node")}
    way = next(w for w in root.iter("way") if w.get("id") == "1")
    return np.array([nodes[nd.get("ref")] for nd in way.iter("nd")])


def test_a_kink_of_a_way_becomes_a_bend_of_small_heading_steps():
    """s27: a 17° kink (Monaco's edge 1481) left 0.1 m between a lane-centre car and the kerb; rounded,
    no step of the way turns more than CORNER_STEP_DEG and the ends stay where they were."""
    from sncosim.osm import CORNER_STEP_DEG, round_corners

    turn = np.radians(17.0)
    pts = [(0.0, 0.0), (50.0, 0.0), (50.0 + 50.0 * np.cos(turn), 50.0 * np.sin(turn))]
    root = _way_tree(pts)
    assert round_corners(root) == 1
    xy = _way_xy(root)
    heading = np.unwrap(np.arctan2(*np.diff(xy, axis=0)[:, ::-1].T))
    # coordinates are written to 1e-7 degrees (1.1 cm): about 0.4° of noise on the 1.5 m chords
    assert np.degrees(np.abs(np.diff(heading))).max() <= CORNER_STEP_DEG + 0.5
    assert np.allclose(xy[0], pts[0], atol=1e-3) and np.allclose(xy[-1], pts[-1], atol=1e-3)
    assert np.degrees(heading[-1] - heading[0]) == pytest.approx(17.0, abs=0.05)


@pytest.mark.parametrize("shared, tagged", [((1,), ()), ((), (1,))])
def test_junction_and_signal_nodes_keep_their_kink(shared, tagged):
    from sncosim.osm import round_corners

    root = _way_tree([(0.0, 0.0), (50.0, 0.0), (90.0, 30.0)], shared=shared, tagged=tagged)
    assert round_corners(root) == 0
    assert len(_way_xy(root)) == 3


def test_an_imported_bend_has_no_kink_in_its_lanes(tmp_path):
    """The rounding reaches SUMO: the imported network's lanes turn by small steps (a town whose
    streets have a 20° kink between junctions)."""
    import sumolib

    osm = _osm_cross(tmp_path / "town.osm")
    text = osm.read_text()
    # move the interior node (1, 0) of way 100 north by 36 m: two kinks of about 20° each side
    text = text.replace(f'lat="{0.0:.7f}" lon="{0.0009:.7f}"', f'lat="{0.0009 * 0.36:.7f}" lon="{0.0009:.7f}"', 1)
    osm.write_text(text)
    for radius, worst in ((0.0, 15.0), (50.0, None)):
        r = import_osm(osm, tmp_path / f"net{radius:g}", end_s=200.0, corner_radius_m=radius)
        steps = []
        for edge in sumolib.net.readNet(str(r.net)).getEdges():
            if edge.getID().lstrip("-").split("#")[0] != "100":
                continue
            for lane in edge.getLanes():
                shape = np.array(lane.getShape())
                if len(shape) >= 3 and lane.allows("passenger"):
                    h = np.unwrap(np.arctan2(*np.diff(shape, axis=0)[:, ::-1].T))
                    steps.append(np.degrees(np.abs(np.diff(h))).max())
        if worst is None:
            assert steps and max(steps) <= 5.0, steps
        else:
            assert steps and max(steps) >= worst, steps
