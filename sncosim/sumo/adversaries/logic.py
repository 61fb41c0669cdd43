"""The adversaries' decisions, without SUMO: what an intensity means in numbers, when a
time-synchronised kind fires, and where two paths through a junction meet.

Intensity runs from 0 (the kind's mildest setting: a near miss at most) to 1 (its worst). Every
number below is a named constant with its unit and its source; ``settings`` turns one
AdversarySpec (kind, intensity, params overrides) into the frozen numbers its behaviour uses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

import numpy as np
import shapely
from shapely.geometry import LineString, Point

# ------------------------------------------------------------------ SUMO's own numbers

# SUMO's passenger-car defaults (sumo.dlr.de "Vehicle Type Parameter Defaults"): decel 4.5 m/s^2,
# emergencyDecel 9 m/s^2, accel 2.6 m/s^2, minGap 2.5 m, tau 1 s.
SUMO_DECEL_MPS2 = 4.5
SUMO_EMERGENCY_DECEL_MPS2 = 9.0
SUMO_ACCEL_MPS2 = 2.6
# speedMode bits (sumo.dlr.de TraCI "speed mode"): 0 safe speed, 1 max accel, 2 max decel,
# 3 right of way at the junction, 4 brake for red, 5 right of way inside the junction.
SPEED_MODE_DEFAULT = 31
SPEED_MODE_IGNORE_JUNCTION = 0b000111  # keeps its leader and its own limits; ignores red and right of way
SPEED_MODE_RAW = 0  # no check at all: decelerations beyond the type's decel
# laneChangeMode 0: no autonomous change and no safety check on a commanded one
# (measured: changeLane into a short gap is refused under 1621 and 512, done under 0: docs/sumo.md)
LANE_CHANGE_MODE_FORCED = 0

# ------------------------------------------------------------------ timing

MIN_TTA_SPEED_MPS = 0.5  # below this the ego is taken as waiting: no time to arrival (inf)
ARM_TTA_S = 10.0  # s of ego time to arrival at which preparatory spawns (dilemma leader, blocker) may happen
# s of the ego's speed ahead of its place where a leader is inserted: the ego's type has tau 1.5 s
# (sncosim/data/ego_vtype.add.xml) and SUMO refuses to insert inside the follower's secure gap
LEADER_INSERT_AHEAD_S = 1.5
LEADER_LEAD_S = 1.5  # s before its trigger a leader is placed (too early and the ego has dropped back)
YELLOW_LEAD_S = 3.0  # s before the ego's green ends that the dilemma leader is placed
ARM_DISTANCE_M = 120.0  # m before its stop line from which a blocker stands (whatever the ego's speed)
# CARLA ScenarioRunner, "opposite vehicle running a red light": released when the ego is 2.2 s
# from the conflict point (notes/adversaries.md); our default for crossing kinds is a little earlier
# so a spawned actor has room to reach its speed.
CARLA_TRIGGER_TTA_S = 2.2
MIN_SPAWN_BEFORE_LINE_M = 3.0  # m: a spawned actor starts at least this far before its stop line
SPAWN_CLEAR_M = 8.0  # m around a spawn position that must be free of other vehicles
MIN_PEDESTRIAN_TRIGGER_S = 1.5  # s of ego TTA: a pedestrian starts no later (a step-out the ego can still see)
TAKEOVER_MAX_FROM_LINE_M = 15.0  # m: a queued background vehicle this close to its line can be taken over


def lerp(lo: float, hi: float, intensity: float) -> float:
    """``lo`` at intensity 0, ``hi`` at 1, linear between (intensity clipped to [0, 1])."""
    i = min(max(float(intensity), 0.0), 1.0)
    return lo + (hi - lo) * i


def time_to_arrival(distance_m: float, speed_mps: float) -> float:
    """s to cover ``distance_m`` at constant ``speed_mps``; inf when (nearly) standing; 0 once past."""
    if distance_m <= 0.0:
        return 0.0
    if speed_mps < MIN_TTA_SPEED_MPS:
        return math.inf
    return distance_m / speed_mps


def time_to_cover(distance_m: float, v0_mps: float, accel_mps2: float, v_max_mps: float) -> float:
    """s to cover ``distance_m`` starting at ``v0_mps``, accelerating at ``accel_mps2`` up to
    ``v_max_mps`` and holding it (a released queued vehicle)."""
    if distance_m <= 0.0:
        return 0.0
    v0, vm = max(v0_mps, 0.0), max(v_max_mps, MIN_TTA_SPEED_MPS)
    if v0 >= vm or accel_mps2 <= 0.0:
        return distance_m / max(v0, MIN_TTA_SPEED_MPS)
    d_acc = (vm * vm - v0 * v0) / (2.0 * accel_mps2)
    if d_acc >= distance_m:
        return (-v0 + math.sqrt(v0 * v0 + 2.0 * accel_mps2 * distance_m)) / accel_mps2
    return (vm - v0) / accel_mps2 + (distance_m - d_acc) / vm


def fires(tta_s: float, trigger_tta_s: float) -> bool:
    """A time-synchronised kind fires once the ego's time to arrival has come down to its trigger."""
    return math.isfinite(tta_s) and tta_s <= trigger_tta_s


# SUMO inserts a vehicle with a given departSpeed only if it could stop before every link ahead that
# it may not pass (a red, or a link that never turns 'G'); otherwise it delays the insertion, or drops
# the vehicle with "will not be able to depart ... never switches to 'G'". The default car type's
# decel (m/s^2) and tau (s) in Krauss's safe stop speed; INSERTION_SPEED_MARGIN keeps clear of the edge.
INSERTION_DECEL_MPS2 = 4.5
INSERTION_TAU_S = 1.0
INSERTION_SPEED_MARGIN = 0.9


def insertable_speed(distance_m: float, decel_mps2: float = INSERTION_DECEL_MPS2,
                     tau_s: float = INSERTION_TAU_S) -> float:
    """m/s: the highest speed at which SUMO accepts an insertion ``distance_m`` before a link the
    vehicle must stop at (Krauss's safe stop speed -b tau + sqrt((b tau)^2 + 2 b d), with a margin)."""
    bt = decel_mps2 * tau_s
    return INSERTION_SPEED_MARGIN * (-bt + math.sqrt(bt * bt + 2.0 * decel_mps2 * max(distance_m, 0.0)))


def stop_decel(speed_mps: float, distance_m: float) -> float:
    """m/s^2 needed to stop from ``speed_mps`` within ``distance_m`` (inf at 0 m)."""
    return math.inf if distance_m <= 0.0 else speed_mps * speed_mps / (2.0 * distance_m)


# ------------------------------------------------------------------ geometry


def path_crossing(path_a: np.ndarray, path_b: np.ndarray, min_s_b: float = 0.0) -> tuple[float, float] | None:
    """Where path B first meets path A, as arc lengths (m) along A and along B; None when they do
    not meet. Shared stretches (a merge) count from where they start. Only B-points at arc length
    >= ``min_s_b`` count (a foe's in-lane ending at the same stop line as A's is no conflict)."""
    a, b = LineString(path_a), LineString(path_b)
    inter = shapely.intersection(a, b)
    if inter.is_empty:
        return None
    pts = shapely.get_coordinates(inter)
    best = None
    for x, y in pts:
        sb = b.project(Point(x, y))
        if sb < min_s_b - 1e-6:
            continue
        sa = a.project(Point(x, y))
        if best is None or sa < best[0]:
            best = (float(sa), float(sb))
    return best


def point_at(path: np.ndarray, s: float) -> tuple[float, float, float]:
    """(x, y, heading rad CCW from +x) at arc length ``s`` (m) along ``path`` (clipped to its ends)."""
    line = LineString(path)
    s = min(max(s, 0.0), line.length)
    p = line.interpolate(s)
    q = line.interpolate(min(s + 0.5, line.length)) if s + 0.5 <= line.length else p
    r = line.interpolate(max(s - 0.5, 0.0)) if q is p else p
    dx, dy = (q.x - r.x, q.y - r.y)
    return float(p.x), float(p.y), math.atan2(dy, dx) if (dx or dy) else 0.0


# ------------------------------------------------------------------ settings per kind


@dataclass(frozen=True)
class CrossingSettings:
    """A foe crossing or merging into the ego's path through the junction (runner, left-turner,
    gap-taker, turning truck): it reaches the conflict point ``offset_s`` after the ego would
    (negative: before it), driving at ``speed_mps``; released at ego TTA ``trigger_tta_s``."""

    speed_mps: float
    offset_s: float
    trigger_tta_s: float
    accel_mps2: float = 3.0  # m/s^2 a released queued vehicle pulls away with (brisk: SUMO's 2.6 + 15 %)
    length_m: float = 0.0  # m, a spawned actor's length (0: the vType's)


@dataclass(frozen=True)
class BrakeSettings:
    """A leader that brakes at ``decel_mps2`` to a stop when the ego's TTA to its stop line reaches
    ``trigger_tta_s`` (sudden brake) or when its signal turns yellow (dilemma); it follows the ego's
    route ``headway_s`` ahead of it; holds still ``hold_s``. ``go_late`` 1: it runs the yellow/red instead."""

    decel_mps2: float
    headway_s: float
    trigger_tta_s: float
    hold_s: float = 4.0
    go_late: float = 0.0


@dataclass(frozen=True)
class CutInSettings:
    """A neighbour-lane vehicle that moves into the ego's lane ``gap_m`` ahead of the ego's front
    bumper (its rear to the ego's front), ``slower_mps`` slower than the ego, with lateral speed
    ``lateral_mps`` (sublane model), when the ego's TTA to its stop line reaches ``trigger_tta_s``."""

    gap_m: float
    slower_mps: float
    lateral_mps: float
    trigger_tta_s: float


@dataclass(frozen=True)
class BlockerSettings:
    """A vehicle standing in the ego's exit lane ``past_m`` after the junction (its rear)."""

    past_m: float
    length_m: float = 5.0


@dataclass(frozen=True)
class PedestrianSettings:
    """A pedestrian that walks across the ego's crosswalk at ``speed_mps`` against its signal and
    reaches the ego's path ``offset_s`` after the ego would; starts at ego TTA ``trigger_tta_s``
    at the latest (earlier when it has further to walk)."""

    speed_mps: float
    offset_s: float
    trigger_tta_s: float


@dataclass(frozen=True)
class FollowerSettings:
    """``count`` followers behind the ego at time headway ``headway_s`` with SUMO's driverstate
    device (awareness down to ``min_awareness``), action step ``action_step_s`` and ``tau_s``."""

    count: float
    headway_s: float
    action_step_s: float
    min_awareness: float
    tau_s: float
    error_scale: float = 1.0  # x SUMO's driverstate error coefficients (DRIVERSTATE_ERRORS)


# SUMO's driverstate device defaults (sumo.dlr.de "Driver State"): the perception-error coefficients
# an inattentive follower has scaled by FollowerSettings.error_scale
DRIVERSTATE_ERRORS = {"errorNoiseIntensityCoefficient": 0.2, "speedDifferenceErrorCoefficient": 0.15,
                      "headwayErrorCoefficient": 0.75}


def _crossing(spec, speed: tuple[float, float], offset: tuple[float, float], trigger: float,
              length: tuple[float, float] = (0.0, 0.0)) -> CrossingSettings:
    i = spec.intensity
    return CrossingSettings(speed_mps=lerp(*speed, i), offset_s=lerp(*offset, i), trigger_tta_s=trigger,
                            length_m=lerp(*length, i))


def settings(spec):
    """The numbers of one AdversarySpec: the kind's intensity mapping, then ``trigger_tta_s`` and
    ``params`` overrides (a param named as a settings field replaces it; unknown names: ValueError)."""
    i = spec.intensity
    k = spec.kind
    if k == "red_light_runner":  # 8 -> 14 m/s; arrives 2 s after the ego (a near miss) -> together
        s = _crossing(spec, (8.0, 14.0), (2.0, 0.0), 3.0)
    elif k == "left_turn_no_yield":  # oncoming left-turner at 5 -> 9 m/s; 2 s after -> 0.3 s before the ego
        s = _crossing(spec, (5.0, 9.0), (2.0, -0.3), 3.0)
    elif k == "gap_taker":  # minor-road / right-turner enters 3 s -> 0.5 s ahead of the ego, slow (4 -> 7 m/s)
        s = _crossing(spec, (4.0, 7.0), (-3.0, -0.5), 3.5)
    elif k == "turning_truck":  # 10 -> 18 m truck or bus turning at 4 -> 7 m/s; 2 s after -> 1 s before
        s = _crossing(spec, (4.0, 7.0), (2.0, -1.0), 4.0, length=(10.0, 18.0))
    elif k == "sudden_brake_leader":  # SUMO's decel 4.5 -> emergency 9 m/s^2, 2.0 -> 1.0 s ahead
        s = BrakeSettings(decel_mps2=lerp(SUMO_DECEL_MPS2 + 1.0, SUMO_EMERGENCY_DECEL_MPS2, i),
                          headway_s=lerp(2.0, 1.0, i), trigger_tta_s=2.5)
    elif k == "yellow_dilemma_leader":  # brakes at yellow onset at 5.5 -> 9 m/s^2, placed 2.0 -> 1.2 s ahead
        s = BrakeSettings(decel_mps2=lerp(SUMO_DECEL_MPS2 + 1.0, SUMO_EMERGENCY_DECEL_MPS2, i),
                          headway_s=lerp(2.0, 1.2, i), trigger_tta_s=math.inf)
    elif k == "cut_in":  # gap 12 -> 4 m, 0 -> 1.5 m/s slower, lateral 1 -> 3 m/s (SUMO's maxSpeedLat is 1)
        s = CutInSettings(gap_m=lerp(12.0, 4.0, i), slower_mps=lerp(0.0, 1.5, i), lateral_mps=lerp(1.0, 3.0, i),
                          trigger_tta_s=4.0)
    elif k == "blocked_lane":  # stands 40 -> 5 m past the junction
        s = BlockerSettings(past_m=lerp(40.0, 5.0, i))
    elif k == "jaywalker":  # walks 1.2 -> 2.5 m/s (a run), reaches the ego's path 2 s after -> 0.3 s before
        s = PedestrianSettings(speed_mps=lerp(1.2, 2.5, i), offset_s=lerp(2.0, -0.3, i), trigger_tta_s=3.0)
    elif k == "inattentive_follower":  # 1 -> 2 followers, headway 1.5 -> 0.5 s, reaction 0.5 -> 2.0 s
        s = FollowerSettings(count=round(lerp(1.0, 2.0, i)), headway_s=lerp(1.5, 0.5, i),
                             action_step_s=lerp(0.5, 2.0, i), min_awareness=lerp(0.5, 0.1, i), tau_s=lerp(1.0, 0.5, i),
                             error_scale=lerp(1.0, 5.0, i))
    else:
        raise ValueError(f"unknown adversary kind {k!r}")
    over = dict(spec.params)
    if spec.trigger_tta_s is not None and hasattr(s, "trigger_tta_s"):
        over.setdefault("trigger_tta_s", spec.trigger_tta_s)
    names = {f.name for f in fields(s)}
    unknown = sorted(set(over) - names)
    if unknown:
        raise ValueError(f"adversary {k}: unknown params {unknown} (known: {sorted(names)})")
    return replace(s, **{n: float(v) for n, v in over.items()})
