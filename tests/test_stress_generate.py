"""`sncosim stress generate` on a network the project does not ship (netgenerate, other seed and
parameters than the shipped ones) and on the shipped scenarios; bad input is one line, exit 2."""

from __future__ import annotations

from pathlib import Path

import pytest
import tomllib

from sncosim.cli import main
from sncosim.config import ConfigError
from sncosim.scenario import load_scenes
from sncosim.stress.generate import generate_stress, plan_entries, resolve_inputs
from sncosim.stress.junctions import approaches, signalized_junctions
from sncosim.stress.timing import TIMINGS

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def random_net(tmp_path_factory) -> Path:
    """A netgenerate random network (seed 11, 1 lane, 16 m/s, signals): not shipped, not tuned on."""
    from sncosim.networks import GeneratedSpec, generate

    out = tmp_path_factory.mktemp("rand")
    generate(GeneratedSpec(name="r11", kind="random", lanes=1, speed=16.0, seed=11, period=6.0), out)
    return out / "r11" / "r11.net.xml"


def test_generate_on_a_generated_network(random_net, tmp_path):
    from sncosim.sumo.network import load_roadmap

    rm = load_roadmap(str(random_net))
    assert len(signalized_junctions(rm)) >= 3
    aps = approaches(rm)
    assert {a.direction for a in aps} == {"straight", "left", "right"}
    for a in aps:  # the route goes through the junction from the approach edge to the exit
        i = a.route.index(a.in_edge)
        assert a.route[i + 1] == a.out_edge and rm.edge_to_node[a.in_edge] == a.junction
        assert a.arrival_s >= 6.0 and 120.0 <= a.approach_m <= 400.0
    inputs = resolve_inputs(random_net)
    assert inputs.route_files == (random_net.with_name("r11.rou.xml"),)
    out = tmp_path / "stress" / "r11.toml"
    path, n = generate_stress(inputs, out, seeds=(3, 4), adversaries=("red_light_runner", "cut_in"),
                              intensities=(0.3, 0.8))
    scenes = load_scenes(path)
    entries = plan_entries(inputs, adversaries=("red_light_runner", "cut_in"), intensities=(0.3, 0.8))
    assert n == len(scenes) == 2 * len(entries) and len(entries) % 4 == 0
    raw = tomllib.loads(path.read_text())
    assert not Path(raw["network"]).is_absolute() and raw["seeds"] == [3, 4]
    assert (path.parent / raw["network"]).resolve() == random_net.resolve()
    timings = {t.replace("_", " ") for t in TIMINGS}
    for s, e in zip(scenes[::2], entries):
        assert s.ego_route == e.approach.route and s.warmup_s == e.warmup_s
        assert s.label.startswith(f"{e.approach.junction} {e.approach.in_edge} {e.approach.direction}, ")
        assert any(t in s.label for t in timings)
        (adv,) = s.adversaries
        assert (adv.kind, adv.intensity, adv.junction) == (*e.adversaries[0], e.approach.junction)
        assert inputs.base_warmup_s <= s.warmup_s < inputs.base_warmup_s + 200
    assert {e.timing for e in entries} == set(TIMINGS)


def test_max_scenes_and_junction_filter(random_net, tmp_path):
    inputs = resolve_inputs(random_net)
    from sncosim.sumo.network import load_roadmap

    j = signalized_junctions(load_roadmap(str(random_net)))[0]
    path, n = generate_stress(inputs, tmp_path / "a.toml", seeds=(1, 2, 3), junctions=[j], max_scenes=10)
    scenes = load_scenes(path)
    assert n == len(scenes) <= 10 and len(scenes) % 3 == 0
    assert all(s.label.startswith(f"{j} ") and not s.adversaries for s in scenes)
    again, _ = generate_stress(inputs, tmp_path / "b.toml", name="a", seeds=(1, 2, 3), junctions=[j], max_scenes=10)
    assert again.read_text() == path.read_text()  # reproducible


def test_generate_from_a_scenario_keeps_its_demand(tmp_path):
    inputs = resolve_inputs(REPO / "scenarios" / "bologna.toml")
    assert len(inputs.additional_files) == 3 and inputs.base_warmup_s == 300.0
    path, n = generate_stress(inputs, tmp_path / "bo.toml", max_scenes=12)
    scenes = load_scenes(path)
    assert n == len(scenes) == 12
    assert scenes[0].additional_files == inputs.additional_files and scenes[0].route_files == inputs.route_files


def test_bad_input_is_one_line(random_net, tmp_path, capsys):
    out = str(tmp_path / "x.toml")
    cases = [
        [str(random_net), "--out", out, "--adversaries", "alien"],
        [str(random_net), "--out", out, "--intensities", "1.5"],
        [str(random_net), "--out", out, "--junctions", "nope"],
        [str(random_net), "--out", out, "--timings", "dusk"],
        [str(tmp_path / "missing.net.xml"), "--out", out],
        [str(REPO / "networks" / "unsignalized" / "unsignalized.net.xml"), "--out", out],  # no signals
    ]
    for args in cases:
        assert main(["stress", "generate", *args]) == 2, args
        err = capsys.readouterr().err.strip()
        assert err.startswith("sncosim: error: ") and "\n" not in err, err
    assert not Path(out).exists()
    with pytest.raises(ConfigError, match="no signalized approach"):
        plan_entries(resolve_inputs(REPO / "networks" / "unsignalized" / "unsignalized.net.xml"))


def test_cli_generate(random_net, tmp_path, capsys):
    out = tmp_path / "c.toml"
    assert main(["stress", "generate", str(random_net), "--out", str(out), "--adversaries", "jaywalker",
                 "--intensities", "0.2,0.9", "--seeds", "5", "--max-scenes", "20"]) == 0
    assert capsys.readouterr().out.strip().endswith(": 20 scenes")
    assert out.read_text().startswith("# Generated by sncosim stress generate:")
    assert len(load_scenes(out)) == 20


def test_no_approach_turns_tighter_than_the_ego_can():
    """s30, Monaco: netconvert cannot fit its kerb radius into the city's tight junctions, and 19 of the
    80 stress approaches turned at up to 0.39 1/m over a car's length, beyond the ego's turning circle
    (0.197 1/m): every planner left the road there. A right angle within 2 m is skipped, a 20 m bend is
    not, and no shipped stress approach is beyond the ego."""
    import dataclasses

    import numpy as np

    from sncosim.roadmap import route_lane_sequence
    from sncosim.stress.junctions import EGO, tightest_turn
    from sncosim.sumo.network import load_roadmap
    from sncosim.types import Lane
    from tests import junction_microscenes as ms

    def lane(lid, pts):
        pts = np.asarray(pts, float)
        return Lane(lid, lid, 0, pts, 3.2, 13.9, True, False, 10.0)

    arc = [(20.0 * np.sin(a), 20.0 * (1 - np.cos(a))) for a in np.linspace(0, np.pi / 2, 30)]
    lanes = {"in": lane("in", [(-30, 0), (0, 0)]), "kink": lane("kink", [(0, 0), (1, 0), (2, 1), (2, 30)]),
             "bend": lane("bend", arc), "jump": lane("jump", [(0, 3.2), (1, 3.2), (2, 4.2), (2, 30)])}
    rm = dataclasses.replace(ms.roadmap(), lanes=lanes)
    assert tightest_turn(rm, ["in", "kink"], EGO.length) > EGO.max_curvature
    assert tightest_turn(rm, ["in", "bend"], EGO.length) == pytest.approx(1 / 20.0, rel=0.15)  # 3° chords
    assert tightest_turn(rm, ["in", "jump"], EGO.length) > EGO.max_curvature  # measured on its own chain
    for name in ("monaco", "bologna", "arterial", "grid"):
        scene_file = tomllib.loads((REPO / "scenarios" / "stress" / f"{name}.toml").read_text())
        net = (REPO / "scenarios" / "stress" / scene_file["network"]).resolve()
        rm = load_roadmap(str(net))
        seqs = [route_lane_sequence(rm, tuple(e["route"])) for e in scene_file["ego"]]
        worst = max(tightest_turn(rm, seq, EGO.length) for seq in seqs)
        assert worst <= EGO.max_curvature, name
