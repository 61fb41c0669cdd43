"""`sncosim networks import-osm`: a hand-written OpenStreetMap file and the vendored Monaco cut
(rebuilt byte for byte), stress scenes generated on the import, bad input as one line (exit 2)."""

from __future__ import annotations

from pathlib import Path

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
