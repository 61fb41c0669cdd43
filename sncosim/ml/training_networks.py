"""The networks the ML planner learns from and is validated on (issue #11: diverse demonstrations).

    python -m sncosim.ml.training_networks --out /tmp/sncosim-nets [--record data/demos --hours 40]

builds every network of :data:`TRAIN_SPECS`, :data:`VAL_SPECS` (picks the checkpoint, closed loop) and
:data:`TEST_SPECS` (the reported figures) with ``sncosim networks generate``
(:func:`sncosim.networks.generate`: netgenerate grid / spider / random, 1-3 lanes, 8-28 m/s,
signalized / priority / all-way-stop, with or without sidewalks and crossings, randomTrips demand)
and, with ``--record``, records demonstrations (``sncosim record``) from the training networks plus
the shipped scenarios of :data:`SHIPPED_TRAIN_SCENARIOS`. Validation and test networks are never
recorded for training (the open-loop study records the validation networks separately, as the set
its ADE is reported on: ``sncosim eval-open-loop ... --study DIR --val-data VALDEMOS``); the three
lists share no seed and are written in the model card.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from sncosim.networks import GeneratedSpec

ROOT = Path(__file__).resolve().parent.parent.parent
# shipped scenarios recorded into the training data (their seeds 1-4 and 1004+; the closed-loop
# evaluation uses seeds 301-310, which are never recorded)
SHIPPED_TRAIN_SCENARIOS = ("intersection", "grid", "arterial", "unsignalized")
DEMAND_PERIOD_S = 1.5  # s between randomTrips departures (denser than the generator's default 2 s)


def _spec(name: str, kind: str, lanes: int, speed: float, junctions: str, sidewalks: bool, seed: int) -> GeneratedSpec:
    return GeneratedSpec(name=name, kind=kind, lanes=lanes, speed=speed, junctions=junctions, sidewalks=sidewalks,
                         seed=seed, period=DEMAND_PERIOD_S)


# training: seeds 1-99; every kind x lane count, speeds spanning 8-28 m/s, three junction types
TRAIN_SPECS: tuple[GeneratedSpec, ...] = (
    _spec("tr_grid_1l_8_p", "grid", 1, 8.0, "priority", True, 1),
    _spec("tr_grid_1l_25_p", "grid", 1, 25.0, "priority", True, 2),
    _spec("tr_grid_2l_14_t", "grid", 2, 13.9, "traffic_light", True, 3),
    _spec("tr_grid_2l_20_t", "grid", 2, 20.0, "traffic_light", False, 4),
    _spec("tr_grid_3l_28_t", "grid", 3, 28.0, "traffic_light", False, 5),
    _spec("tr_grid_1l_11_s", "grid", 1, 11.0, "allway_stop", True, 6),
    _spec("tr_spider_1l_16_p", "spider", 1, 16.0, "priority", True, 7),
    _spec("tr_spider_2l_22_t", "spider", 2, 22.0, "traffic_light", True, 8),
    _spec("tr_spider_3l_13_t", "spider", 3, 13.0, "traffic_light", False, 9),
    _spec("tr_spider_1l_9_s", "spider", 1, 9.0, "allway_stop", True, 10),
    _spec("tr_rand_1l_18_p", "random", 1, 18.0, "priority", True, 11),
    _spec("tr_rand_2l_14_t", "random", 2, 13.9, "traffic_light", True, 12),
    _spec("tr_rand_2l_26_p", "random", 2, 26.0, "priority", False, 13),
    _spec("tr_rand_3l_22_t", "random", 3, 22.0, "traffic_light", True, 14),
    _spec("tr_rand_1l_12_s", "random", 1, 12.0, "allway_stop", False, 15),
    _spec("tr_grid_2l_24_p", "grid", 2, 24.0, "priority", True, 16),
)

# validation / evaluation: seeds 500+, parameter combinations not in TRAIN_SPECS
VAL_SPECS: tuple[GeneratedSpec, ...] = (
    _spec("va_grid_1l_22_t", "grid", 1, 22.0, "traffic_light", True, 501),
    _spec("va_grid_2l_27_p", "grid", 2, 27.0, "priority", True, 502),
    _spec("va_spider_2l_15_p", "spider", 2, 15.0, "priority", True, 503),
    _spec("va_rand_1l_20_t", "random", 1, 20.0, "traffic_light", True, 504),
    _spec("va_rand_2l_10_s", "random", 2, 10.0, "allway_stop", True, 505),
    _spec("va_spider_1l_24_t", "spider", 1, 24.0, "traffic_light", False, 506),
)


# held-out test networks for the figures reported in the model card: seeds 700+, never used for
# training or for picking the checkpoint
TEST_SPECS: tuple[GeneratedSpec, ...] = (
    _spec("te_grid_2l_18_t", "grid", 2, 18.0, "traffic_light", True, 701),
    _spec("te_spider_1l_12_p", "spider", 1, 12.0, "priority", True, 702),
    _spec("te_rand_2l_23_t", "random", 2, 23.0, "traffic_light", True, 703),
    _spec("te_rand_1l_26_p", "random", 1, 26.0, "priority", False, 704),
    _spec("te_spider_3l_20_s", "spider", 3, 20.0, "allway_stop", True, 705),
    _spec("te_grid_1l_15_s", "grid", 1, 15.0, "allway_stop", True, 706),
)


def build(specs, out: Path) -> list[Path]:
    """Generate each network (skipped when its scenario file exists); returns the scenario paths."""
    from sncosim.networks import generate

    paths = []
    for spec in specs:
        scen = out / f"{spec.name}.toml"
        paths.append(scen if scen.is_file() else generate(spec, out))
    return paths


def shipped_scenarios() -> list[Path]:
    return [ROOT / "scenarios" / f"{n}.toml" for n in SHIPPED_TRAIN_SCENARIOS]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sncosim.ml.training_networks", description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, help="folder for the generated networks and scenario files")
    ap.add_argument("--record", default="", help="record training demonstrations into this (new) folder")
    ap.add_argument("--hours", type=float, default=40.0, help="demonstration hours to record")
    ap.add_argument("--scene-s", type=float, default=30.0, help="seconds recorded per scene")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    train = build(TRAIN_SPECS, out)
    val = build(VAL_SPECS, out)
    test = build(TEST_SPECS, out)
    print(json.dumps({"train": [str(p) for p in train], "validation": [str(p) for p in val],
                      "test": [str(p) for p in test]}, indent=1))
    if args.record:
        from sncosim.ml.record import record

        summary = record([str(p) for p in (*train, *shipped_scenarios())], args.record, args.hours,
                         record_s=args.scene_s, workers=args.workers, progress=lambda s: print(s, file=sys.stderr))
        print(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
