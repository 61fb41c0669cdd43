"""The fallback inside real SUMO runs (the lead's episode runner, shipped intersection network)."""

from pathlib import Path

import pytest

pytest.importorskip("libsumo")

from sncosim.fallback.legality import legality_failures  # noqa: E402
from sncosim.planners.fallback import FallbackPlanner  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


class _Recording(FallbackPlanner):
    """Keeps (observation, decision) of the steps whose proposal ran a red light."""

    def __init__(self, base) -> None:
        super().__init__(base)
        self.red: list = []

    def plan(self, observation):
        out = super().plan(observation)
        if "red_light" in out.decision.failed_checks:
            self.red.append((observation, out.decision))
        return out


def test_idm_that_ignores_red_lights_is_caught_at_the_red_light():
    from sncosim.planners.registry import make_planner
    from sncosim.runner.episode import run_episode
    from sncosim.scenario import load_scenes

    # the stress scenario's first scene: the ego meets its signal at red, first in the lane (on
    # intersection.toml an ego that sees 120 m ahead stops behind the queue in all 16 scenes)
    scene = load_scenes(ROOT / "scenarios" / "intersection_redlight.toml")[0]
    planner = _Recording(make_planner("idm-redlight"))
    ep = run_episode(scene, planner)
    assert ep.log.sumo_collisions == ()
    assert planner.red, "the red-light-running proposal was never flagged"
    for obs, d in planner.red:
        assert d.label in ("fallback", "emergency")
        ex = d.executed
        legality = legality_failures(ex.states, ex.dt, obs, planner.context.legality_map)
        assert not legality["red_light"][0] or d.label == "emergency"


def _red_crossings(planner, scene) -> tuple[int, int]:
    """(red lights met, red lights crossed) by ``planner`` in ``scene``: a red link ahead whose
    stop line is behind the front bumper one step later while the link is still red."""
    from sncosim.runner.episode import run_episode

    firsts = []

    class Spy(type(planner)):
        def plan(self, obs, firsts=firsts):
            firsts.append(next((lk for lk in obs.links_ahead if lk.tls_id), None))
            return super().plan(obs)

    spy = Spy.__new__(Spy)
    spy.__dict__.update(planner.__dict__)
    run_episode(scene, spy)
    met, crossed = set(), 0
    for prev, cur in zip(firsts, firsts[1:]):
        if prev is None or prev.state not in "ru":
            continue
        met.add(prev.from_lane)
        passed = cur is None or cur.from_lane != prev.from_lane
        if passed:
            crossed += 1
    return len(met), crossed


def test_fallback_catches_the_red_light_runner_at_every_red_light():
    """The stress scenario puts the ego first at a red line with crossing traffic on green."""
    from sncosim.planners.registry import make_planner
    from sncosim.scenario import load_scenes

    scenes = load_scenes(ROOT / "scenarios" / "intersection_redlight.toml")[::2]
    base = [_red_crossings(make_planner("idm-redlight"), sc) for sc in scenes]
    wrapped = [_red_crossings(make_planner("idm-redlight+fallback"), sc) for sc in scenes]
    assert all(crossed >= 1 for _, crossed in base), base  # without the fallback it runs every red
    assert all(met >= 1 and crossed == 0 for met, crossed in wrapped), wrapped


def _stop_line_speeds(planner, scene) -> tuple[float, int]:
    """(lowest speed within 6 m before a stop-sign / all-way-stop line, steps whose proposal was
    flagged 'stop_sign') over the scene; the link letters come from SUMO's network."""
    from sncosim.runner.episode import run_episode

    speeds, flagged = [], [0]
    plan = planner.plan

    def spy(obs):
        out = plan(obs)
        lk = obs.links_ahead[0] if obs.links_ahead else None
        if lk is not None and lk.state in "sw" and lk.distance < 6.0:
            speeds.append(obs.ego.v)
        if out.decision is not None and "stop_sign" in out.decision.failed_checks:
            flagged[0] += 1
        return out

    planner.plan = spy
    run_episode(scene, planner)
    return (min(speeds) if speeds else float("nan")), flagged[0]


def test_fallback_makes_a_stop_sign_runner_stop_in_sumo():
    """On the unsignalized network (stop sign at J_stop from SUMO's junction letters), an idm that
    ignores signs drives through; wrapped in the fallback it comes to a full stop at the line."""
    from sncosim.planners.registry import make_planner
    from sncosim.scenario import load_scenes

    scene = next(s for s in load_scenes(ROOT / "scenarios" / "unsignalized.toml") if s.ego_route[0] == "TS_T")
    base_v, _ = _stop_line_speeds(make_planner("idm-redlight"), scene)
    fb_v, flagged = _stop_line_speeds(make_planner("idm-redlight+fallback"), scene)
    assert base_v > 3.0, "the base planner was expected to run the stop sign"
    assert flagged > 0 and fb_v < 0.1
