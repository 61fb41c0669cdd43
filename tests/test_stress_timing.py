"""Arrival timing against the signal program: pure checks on hand-built programs, SUMO's offset
convention, and the arrival phase of the SUMO-driven (expert) ego on a generated network that
the timing constants were not fitted on (spider, seed 3; the dev network was a grid, seed 7)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sncosim.stress.audit import arrival
from sncosim.stress.generate import generate_stress, plan_entries, resolve_inputs
from sncosim.stress.timing import (
    LETTER_CLASS,
    RED,
    TIMING_CLASS,
    TIMINGS,
    YELLOW,
    arrival_letter,
    cycle_position,
    intervals,
    target_position,
    warmup_for,
)
from sncosim.sumo.programs import Phase, SignalProgram

PROGRAM = SignalProgram("J", "0", "static", 7.0, (Phase(30, "Gr"), Phase(4, "yr"), Phase(30, "rG"), Phase(4, "ry")))
# s: how far the expert's stop-line crossing may be from the free-flow estimate. Straight and right:
# free road, the estimate includes the slow-down for the turn. Left turns from a permissive green
# yield to oncoming traffic, which no offline estimate sees: only the signal class is checked there.
STRAIGHT_TOLERANCE_S = 1.5
MAX_RUNS = 24  # expert runs (about 0.4 s each)


def test_intervals_merge_and_wrap():
    ivs = intervals(PROGRAM, 1)
    assert [(iv.kind, iv.start, iv.end) for iv in ivs] == [("red", 0, 34), ("green", 34, 64), ("yellow", 64, 68)]
    wrap = SignalProgram("W", "0", "static", 0.0, (Phase(5, "G"), Phase(4, "y"), Phase(30, "r"), Phase(20, "G")))
    assert [(iv.kind, iv.start, iv.end) for iv in intervals(wrap, 0)] == [
        ("yellow", 5, 9), ("red", 9, 39), ("green", 39, 64)]
    assert target_position(wrap, 0, "late_green") == pytest.approx(3.0)
    assert target_position(wrap, 0, "yellow_onset") == pytest.approx(6.0)


def test_target_positions_fall_in_their_class():
    for link in (0, 1):
        for timing in TIMINGS:
            pos = target_position(PROGRAM, link, timing)
            t = pos + PROGRAM.offset + 0.1  # the SUMO time whose state is that cycle position
            assert LETTER_CLASS[arrival_letter(PROGRAM, link, t)] == TIMING_CLASS[timing], (link, timing)
    assert target_position(SignalProgram("A", "0", "static", 0, (Phase(10, "G"),)), 0, "red") is None


@pytest.mark.parametrize("timing", TIMINGS)
def test_warmup_puts_the_arrival_in_the_phase(timing):
    for arrival_s in (6.0, 13.3, 40.0):
        w = warmup_for(PROGRAM, 0, timing, arrival_s, begin_s=0.0, base_warmup_s=60.0)
        assert 60.0 <= w < 60.0 + PROGRAM.cycle_s
        letter = arrival_letter(PROGRAM, 0, w + 0.1 + arrival_s)
        assert LETTER_CLASS[letter] == TIMING_CLASS[timing]


def test_sumo_offset_convention(tmp_path):
    """SUMO 1.28 starts phase 0 at time ``offset``; the state read after the step ending at t is
    cycle position (t - offset - step)."""
    import subprocess

    import libsumo

    from sncosim.networks import sumo_env, sumo_tool

    net = tmp_path / "one.net.xml"
    subprocess.run([str(sumo_tool("netgenerate")), "--grid", "--grid.number", "2", "--grid.attach-length", "100",
                    "--default.junctions.type", "traffic_light", "--tls.default-type", "static", "-o", str(net)],
                   check=True, env=sumo_env(), capture_output=True)
    from sncosim.sumo.programs import read_programs

    tls, base = sorted(read_programs(net).items())[0]
    prog = SignalProgram(tls, "x", "static", 13.0, base.phases)
    add = tmp_path / "tls.add.xml"
    add.write_text("<additional><tlLogic id=\"{}\" type=\"static\" programID=\"x\" offset=\"13\">{}</tlLogic>"
                   "</additional>".format(tls, "".join(f'<phase duration="{p.duration:g}" state="{p.state}"/>'
                                                   for p in base.phases)))
    assert read_programs(net, (add,))[tls] == prog
    libsumo.start(["sumo", "-n", str(net), "-a", str(add), "--step-length", "0.1", "--no-warnings"])
    try:
        for _ in range(int(2 * prog.cycle_s / 0.1)):
            libsumo.simulationStep()
            t = libsumo.simulation.getTime()
            state = libsumo.trafficlight.getRedYellowGreenState(tls)
            assert state == "".join(arrival_letter(prog, i, t) for i in range(len(state))), t
    finally:
        libsumo.close()
    assert cycle_position(prog, 13.1) == pytest.approx(0.0)


@pytest.fixture(scope="module")
def spider(tmp_path_factory) -> Path:
    from sncosim.networks import GeneratedSpec, generate

    out = tmp_path_factory.mktemp("spider")
    generate(GeneratedSpec(name="sp", kind="spider", lanes=1, speed=16.7, seed=3, period=12.0, sidewalks=False), out)
    return out / "sp" / "sp.net.xml"


def test_expert_arrives_in_the_planned_phase(spider, tmp_path):
    from sncosim.runner.episode import run_expert
    from sncosim.scenario import load_scenes
    from sncosim.sumo.network import load_roadmap
    from sncosim.sumo.programs import read_programs

    inputs = resolve_inputs(spider, base_warmup_s=20.0)
    entries = plan_entries(inputs)
    roadmap = load_roadmap(str(spider))
    path, n = generate_stress(inputs, tmp_path / "sp_stress.toml", seeds=(1,))
    scenes = load_scenes(path)
    assert n == len(scenes) == len(entries) >= 8
    checked = 0
    left: list[bool] = []
    hits = 0
    program = read_programs(spider)
    for scene, e in zip(scenes, entries):
        assert scene.ego_route == e.approach.route and scene.warmup_s == e.warmup_s
        assert e.approach.junction in scene.label and e.timing.replace("_", " ") in scene.label
        predicted = scene.ego_depart_s + 0.1 + e.approach.arrival_s
        if e.approach.upstream_signals or len(left) + checked >= MAX_RUNS:
            continue  # a red upstream may delay the ego: the free-flow estimate does not hold
        ep = run_expert(scene)
        t, letter = arrival(ep.log.times, ep.next_links, roadmap.stop_lines[e.approach.stop_lane], ep.log.ego[:, 3])
        want = TIMING_CLASS[e.timing]
        got = LETTER_CLASS.get(letter)
        # the classes the link shows within the tolerance of the predicted arrival
        window = {LETTER_CLASS.get(arrival_letter(program[e.approach.tls_id], e.approach.link_index, predicted + d))
                  for d in np.arange(-STRAIGHT_TOLERANCE_S, STRAIGHT_TOLERANCE_S + 0.05, 0.1)}
        if e.approach.direction == "left":  # may wait for oncoming traffic past the green: counted only
            left.append(got == want or got in window)
            continue
        if want == RED or got == RED:  # the expert stops at the line: it arrived while red
            assert RED in window and (got == RED) == (want == RED or t > predicted + STRAIGHT_TOLERANCE_S) or \
                want == YELLOW, (scene.label, t, letter, predicted)
        else:
            assert got in window and abs(t - predicted) <= STRAIGHT_TOLERANCE_S, (scene.label, t, letter, predicted)
        checked += 1
        hits += got == want
    assert checked >= 12
    assert hits >= 0.75 * checked, (hits, checked)
    assert sum(left) >= len(left) / 2, left


def test_audit_checks_a_generated_scene(tmp_path):
    from sncosim.scenario import load_scenes
    from sncosim.stress.audit import check_scene, main

    repo = Path(__file__).resolve().parent.parent
    inputs = resolve_inputs(repo / "scenarios" / "intersection.toml", base_warmup_s=30.0)
    path, _ = generate_stress(inputs, tmp_path / "ix.toml", timings=("early_green", "red"), junctions=["C"])
    scenes = [s for s in load_scenes(path) if " W_in straight, " in s.label]
    assert [s.label.split(", ")[1] for s in scenes] == ["early green", "red"]
    for s in scenes:
        c = check_scene(s)
        assert c.hit and c.observed_s is not None, c
    assert main([str(path), "--scenes", "1"]) == 0
