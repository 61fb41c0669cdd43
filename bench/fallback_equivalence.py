"""Are the fallback layer's decisions bit-identical to those of a git revision? (issue #12's fast paths)

    python bench/fallback_equivalence.py [--baseline main] [--seeds 4] [--n 60]

Builds one set of observations and proposals here (pickled, so both sides decide on the same
inputs): bench/fallback.py's micro-scenes (red light, green light, blocked lane) for each seed, and
random tests/junction_microscenes.py scenes (lights and stop signs at any distance, a leader,
oncoming, crossing, behind, parked, cutting-in and free agents, pedestrians on a crosswalk, the ego
off its lane or turned, the left-turn route through the junction, proposals that run straight, curve
towards the kerb or the oncoming lane, brake or jerk, or hold a NaN), each under several configs
(both predictors, ablations). Each side runs ``decide`` in a fresh process (git revision REV's
``sncosim`` package exported to a temporary folder, then the working tree's); where the proposal
was the bench's green-light one, the decision's executed trajectory is decided on again. Every
decision's label, failed checks, candidate family and executed trajectory (``np.array_equal`` of
the states, t0, dt) must match exactly. Exit status 1 on any difference.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_v] = "1"

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import pickle  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
# the sncosim package comes from PYTHONPATH in a worker (a revision's export or the working tree);
# ROOT last, for the tests' micro-scenes
sys.path.insert(0 if "--worker" not in sys.argv else len(sys.path), str(ROOT))

from bench.revision import export_sncosim  # noqa: E402

CONFIGS = {  # name -> FallbackConfig keyword arguments
    "ctrv": {},
    "lane": {"predictor": "lane"},
    "no-proposal_path": {"off": frozenset({"proposal_path"})},
    "no-collision": {"off": frozenset({"collision"})},
    "no-legality,no-stopping": {"off": frozenset({"legality", "stopping"})},
}
MAPS = ("micro", "micro-surface")
SCENARIOS = ("arterial", "grid", "intersection", "unsignalized")


def random_scene(rng: np.random.Generator):
    """A random junction micro-scene (as tests/test_fallback_fast.py's hypothesis strategy draws them)
    and a proposal: (observation, proposal)."""
    from sncosim.types import AgentKind, EgoState, Observation
    from tests import junction_microscenes as ms

    left = rng.random() < 0.2
    v0 = float(rng.uniform(0.0, 14.0))
    y0 = float(rng.choice([rng.uniform(-0.3, 0.3), rng.uniform(-1.5, 1.5), rng.uniform(1.0, 3.6)]))
    th0 = float(rng.uniform(-0.15, 0.15))
    x0 = float(rng.choice([0.0, rng.uniform(0.0, 50.0)]))
    light = str(rng.choice(list("rGyYsgmo")))
    x_line = float(rng.uniform(x0 + 6.0, x0 + 70.0))
    agents = []
    for i in range(int(rng.integers(0, 20))):
        kind = rng.choice(("lead", "oncoming", "crossing", "behind", "parked", "cutin", "free"))
        x = float(rng.uniform(-40.0, 80.0))
        v = float(rng.uniform(0.0, 13.0))
        if kind == "lead":
            agents.append(ms.agent(f"a{i}", x0 + abs(x) + 6.0, 0.0, v=v, stopped_for_s=float(rng.choice([0.0, 5.0]))))
        elif kind == "oncoming":
            agents.append(ms.agent(f"a{i}", x, ms.LANE_W, theta=np.pi, v=v, lane_id=str(rng.choice(["w_0", "wa_0"]))))
        elif kind == "crossing":
            agents.append(ms.agent(f"a{i}", ms.JUNCTION_X + 1.6, x - 20.0, theta=np.pi / 2, v=v,
                                   lane_id=str(rng.choice(["n_0", ":j_1_0"]))))
        elif kind == "behind":
            agents.append(ms.agent(f"a{i}", x0 - abs(x) - 6.0, 0.0, v=v))
        elif kind == "parked":
            agents.append(ms.agent(f"a{i}", x, ms.LANE_W + 2.6, v=0.0, stopped_for_s=60.0, lane_id="w_0"))
        elif kind == "cutin":
            agents.append(ms.agent(f"a{i}", x0 + abs(x) + 4.0, 1.8, theta=-0.35, v=v, lane_id="w_0"))
        else:
            agents.append(ms.agent(f"a{i}", x, float(rng.uniform(-4.0, 7.0)), theta=float(rng.uniform(-np.pi, np.pi)),
                                   v=v, lane_id=str(rng.choice(["e_0", "w_0"]))))
    peds = []
    for i in range(int(rng.integers(0, 4))):
        peds.append(f"p{i}")
        agents.append(ms.agent(f"p{i}", x_line + 2.0 + float(rng.uniform(0.0, 2.0)), float(rng.uniform(-3.0, 6.0)),
                               theta=float(rng.choice([np.pi / 2, -np.pi / 2])), v=float(rng.uniform(0.0, 2.0)),
                               kind=AgentKind.PEDESTRIAN, length=0.5, width=0.6, lane_id=":c"))
    route = ms.left_turn_route() if left else None
    foes = ()
    if rng.random() < 0.3 and agents:
        foes = (ms.junction_foe(agents[0].id, float(rng.uniform(0, 40)), float(rng.uniform(-5, 40)),
                                must_yield=bool(rng.random() < 0.7)),)
    obs = ms.observation(v=v0, x=x0, y=y0, theta=th0, a=float(rng.uniform(-3.0, 1.5)), agents=agents,
                         crosswalks=(ms.crosswalk(x_line + 2.0, peds=tuple(peds)),) if peds else (),
                         route_=route, junction_foes=foes, kappa=float(rng.uniform(-0.02, 0.02)),
                         tls_states={"tl": str(rng.choice(["rr", "GG", "gr", "yG", "rG"]))})
    obs = ms.with_stop_line(obs, light, x_line)
    if left:
        lk = obs.links_ahead[0]
        lk = type(lk)(**{**lk.__dict__, "via_lane": ":j_2_0", "to_lane": "n2_0"})
        obs = Observation(**{**obs.__dict__, "links_ahead": (lk,)})
    kind = rng.choice(("straight", "curve", "brake", "jerk", "nan", "turn", "drift"))
    if kind == "drift":  # a green road ahead and a proposal drifting slowly towards the kerb (the kerb buffer)
        obs = Observation(**{**obs.__dict__, "agents": (), "crosswalks": (), "links_ahead": (), "junction_foes": (),
                             "ego": EgoState(**{**obs.ego.__dict__, "kappa": 0.0, "a": 0.0, "theta": 0.0,
                                                "y": float(rng.uniform(-0.42, -0.3))})})
        length = max(obs.ego.v, 1.0) * 4.0  # m of travel: a lateral drift of 12-28 cm
        prop = ms.constant(obs, kappa=-2.0 * float(rng.uniform(0.12, 0.28)) / length**2)
    elif kind == "straight":
        prop = ms.constant(obs)
    elif kind == "curve":  # towards the kerb (right) or the oncoming lane (left)
        prop = ms.constant(obs, kappa=float(rng.choice([-1.0, 1.0]) * rng.uniform(0.005, 0.08)))
    elif kind == "brake":
        prop = ms.constant(obs, a0=float(rng.uniform(-6.0, -1.0)), jerk=float(rng.uniform(0.0, 2.0)))
    elif kind == "jerk":
        prop = ms.constant(obs, jerk=float(rng.uniform(-12.0, 12.0)))
    elif kind == "turn":
        prop = ms.constant(obs, kappa=float(rng.uniform(0.05, 0.12)) if left else -0.06)
    else:
        prop = ms.constant(obs)
        states = prop.states.copy()
        states[int(rng.integers(1, len(states))):, int(rng.integers(0, 7))] = np.nan
        prop = type(prop)(t0=prop.t0, dt=prop.dt, states=states)
    if rng.random() < 0.1:  # a standing ego
        ego = EgoState(**{**obs.ego.__dict__, "v": 0.0, "a": 0.0})
        obs = Observation(**{**obs.__dict__, "ego": ego})
        prop = ms.constant(obs)
    return obs, prop


def jobs(seeds: int, n: int, scenarios: list[str]) -> list[tuple[str, str, object, object, bool]]:
    """(map, config name, observation, proposal, decide again on the executed trajectory) per decision; the
    map is 'micro' (tests/junction_microscenes.py's roadmap), 'micro-surface' (the same with its drivable
    area as the road surface: the kerb rule and the kerb buffer) or a SUMO network file."""
    from bench.fallback import scene
    from sncosim.ml.record import last_frame_observations
    from tests import junction_microscenes as ms

    out = []
    for seed in range(seeds):
        rng = np.random.default_rng(1000 + seed)
        for red, blocked in ((True, False), (False, False), (True, True)):
            for _ in range(n):
                obs = scene(rng, red, blocked)
                out.append((str(rng.choice(MAPS)), "ctrv", obs, ms.constant(obs), not red))
        for _ in range(n):
            obs, prop = random_scene(rng)
            for name in CONFIGS:
                out.append((str(rng.choice(MAPS)) if obs.agents else "micro-surface", name, obs, prop,
                            bool(rng.random() < 0.3)))
    rng = np.random.default_rng(7)
    for scenario in scenarios:  # real kerbs: SUMO's cars' observations with straight, curving and braking proposals
        network, observations = last_frame_observations(scenario)
        for obs in observations:
            for kappa in (0.0, -0.03, 0.03, -0.1, 0.1):
                out.append((network, str(rng.choice(("ctrv", "lane"))), obs, ms.constant(obs, kappa=kappa), True))
            out.append((network, "ctrv", obs, ms.constant(obs, a0=-3.0, jerk=1.0), False))
    return out


def _record(d) -> tuple:
    return (d.label, d.failed_checks, d.candidate_family, d.executed.t0, d.executed.dt, d.executed.states)


def worker(job_file: str, out_file: str) -> None:
    """Decide on every job with the importable sncosim; pickle the records."""
    from sncosim.fallback import FallbackConfig, FallbackContext, decide
    from tests import junction_microscenes as ms

    with open(job_file, "rb") as fh:
        todo = pickle.load(fh)
    from sncosim.sumo.network import load_roadmap

    contexts = {}
    records = []
    for map_key, name, obs, prop, again in todo:
        if (map_key, name) not in contexts:
            if map_key.startswith("micro"):
                rm = ms.roadmap()
                rm = dataclasses.replace(rm, road_surface=rm.drivable_area) if map_key == "micro-surface" else rm
            else:
                rm = load_roadmap(map_key)
            contexts[map_key, name] = FallbackContext.build(rm, FallbackConfig(**CONFIGS[name]))
        d = decide(obs, prop, contexts[map_key, name])
        rec = [_record(d)]
        if again:
            rec.append(_record(decide(obs, d.executed, contexts[map_key, name])))
        records.append(rec)
    with open(out_file, "wb") as fh:
        pickle.dump(records, fh)


def compare(base: list, ours: list) -> list[str]:
    """Differences between two record lists, one line each."""
    diffs = []
    for i, (rb, ro) in enumerate(zip(base, ours, strict=True)):
        for k, (b, o) in enumerate(zip(rb, ro, strict=True)):
            fields = ("label", "failed_checks", "candidate_family", "t0", "dt")
            for name, x, y in zip(fields, b[:5], o[:5]):
                if x != y:
                    diffs.append(f"job {i} decision {k}: {name} {x!r} != {y!r}")
            if not np.array_equal(b[5], o[5], equal_nan=True) or b[5].dtype != o[5].dtype:
                diffs.append(f"job {i} decision {k}: executed states differ (max |diff| "
                             f"{np.nanmax(np.abs(b[5] - o[5])) if b[5].shape == o[5].shape else 'shape'})")
    return diffs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", default="main", help="git revision to compare with (default main)")
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--n", type=int, default=60, help="scenes per bench case and random scenes, per seed")
    ap.add_argument("--scenarios", default=",".join(SCENARIOS), help="SUMO scenarios/NAME.toml, '' for none")
    ap.add_argument("--worker", nargs=2, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        worker(*args.worker)
        return
    with tempfile.TemporaryDirectory(prefix="fallback_equiv_") as tmp:
        base_src = export_sncosim(args.baseline, Path(tmp))
        job_file = Path(tmp) / "jobs.pkl"
        todo = jobs(args.seeds, args.n, [str(ROOT / "scenarios" / f"{name}.toml")
                                         for name in args.scenarios.split(",") if name])
        job_file.write_bytes(pickle.dumps(todo))
        results = {}
        for label, src in ((args.baseline, base_src), ("working tree", ROOT)):
            out_file = Path(tmp) / f"{'base' if src == base_src else 'ours'}.pkl"
            env = {**os.environ, "PYTHONPATH": str(src)}
            subprocess.run([sys.executable, __file__, "--worker", str(job_file), str(out_file)], env=env, check=True)
            results[label] = pickle.loads(out_file.read_bytes())
    base, ours = results[args.baseline], results["working tree"]
    n_dec = sum(len(r) for r in ours)
    labels: dict[str, int] = {}
    seen: dict[str, int] = {}  # failed checks and chosen families
    for rec in ours:
        for r in rec:
            labels[r[0]] = labels.get(r[0], 0) + 1
            for key in (*r[1], r[2]):
                seen[key] = seen.get(key, 0) + 1
    diffs = compare(base, ours)
    print(f"{len(todo)} jobs, {n_dec} decisions ({', '.join(f'{k} {v}' for k, v in sorted(labels.items()))}) "
          f"under {len(CONFIGS)} configs: {len(diffs)} differences from {args.baseline}")
    print("causes and families: " + ", ".join(f"{k} {v}" for k, v in sorted(seen.items()) if k))
    for line in diffs[:20]:
        print("  " + line)
    sys.exit(1 if diffs else 0)


if __name__ == "__main__":
    main()
