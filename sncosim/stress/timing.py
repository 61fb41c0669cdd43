"""Timing the ego's arrival at a stop line against a static signal program.

The ego is inserted at ``begin_s + warmup_s`` (one step later in SUMO: ``vehicle.add`` with
``depart="now"``) at the start of its route's first lane with ``departSpeed="max"``, so on a free
road it reaches the stop line after ``sum(lane length / lane speed limit)`` along the route
(:func:`sncosim.stress.junctions.free_flow_time`). The signal program is periodic: SUMO starts
phase 0 at SUMO time ``offset``, and the state read after the step ending at ``t`` is that of cycle
position ``(t - offset - step) mod cycle`` (measured with SUMO 1.28 on a static program with
offset 7 s; tests/test_stress_timing.py). A timing (early green, late green, yellow onset, red) is
a cycle position of the ego's link; the warm-up is the smallest one >= the base warm-up that puts
the free-flow arrival there.

Everything here is pure (no SUMO).
"""

from __future__ import annotations

from dataclasses import dataclass

from sncosim.sumo.programs import SignalProgram

__all__ = ["TIMINGS", "Interval", "arrival_letter", "cycle_position", "intervals", "target_position",
           "warmup_for"]

TIMINGS = ("early_green", "late_green", "yellow_onset", "red")
GREEN, YELLOW, RED = "green", "yellow", "red"
LETTER_CLASS = {"G": GREEN, "g": GREEN, "y": YELLOW, "Y": YELLOW, "r": RED, "u": RED, "s": RED}
TIMING_CLASS = {"early_green": GREEN, "late_green": GREEN, "yellow_onset": YELLOW, "red": RED}
EARLY_GREEN_S = 2.0  # s after the green starts (the queue ahead has begun to move)
LATE_GREEN_S = 2.0  # s before the green ends
YELLOW_ONSET_S = 1.0  # s after the yellow starts (the dilemma: a stop needs hard braking)
INSERT_DELAY_STEPS = 1  # steps between begin_s + warmup_s and the ego's insertion (depart="now")


@dataclass(frozen=True)
class Interval:
    """A run of phases in which one link shows one signal class: [start, end) s of the cycle
    (end may exceed the cycle when the run wraps around)."""

    kind: str  # green | yellow | red
    start: float
    end: float

    @property
    def length(self) -> float:
        return self.end - self.start


def intervals(program: SignalProgram, link_index: int) -> list[Interval]:
    """The link's signal classes over one cycle, merged across phases (a run that spans the end of
    the cycle is merged with the one at its start). Letters outside LETTER_CLASS (o, O) are
    'other'."""
    runs: list[list] = []
    t = 0.0
    for p in program.phases:
        letter = p.state[link_index] if link_index < len(p.state) else "O"
        kind = LETTER_CLASS.get(letter, "other")
        if runs and runs[-1][0] == kind:
            runs[-1][2] = t + p.duration
        else:
            runs.append([kind, t, t + p.duration])
        t += p.duration
    if len(runs) > 1 and runs[0][0] == runs[-1][0]:
        first = runs.pop(0)
        runs[-1][2] = t + first[2]
    return [Interval(k, s, e) for k, s, e in runs]


def target_position(program: SignalProgram, link_index: int, timing: str) -> float | None:
    """Cycle position (s, in [0, cycle)) at which the ego should reach its stop line for
    ``timing``, or None when the link's program has no such moment (always green, no yellow...).
    Uses the link's longest green (and the yellow / red that follow it)."""
    if timing not in TIMINGS:
        raise ValueError(f"timing {timing!r}: one of {', '.join(TIMINGS)}")
    ivs = intervals(program, link_index)
    cycle = program.cycle_s
    greens = [iv for iv in ivs if iv.kind == GREEN]
    if not greens or len(ivs) < 2:
        return None
    g = max(greens, key=lambda iv: iv.length)
    if timing == "early_green":
        pos = g.start + min(EARLY_GREEN_S, g.length / 3)
    elif timing == "late_green":
        pos = g.end - min(LATE_GREEN_S, g.length / 3)
    elif timing == "yellow_onset":
        after = [iv for iv in ivs if abs(iv.start % cycle - g.end % cycle) < 1e-6]
        if not after or after[0].kind != YELLOW:
            return None
        pos = after[0].start + min(YELLOW_ONSET_S, after[0].length / 2)
    else:
        reds = [iv for iv in ivs if iv.kind == RED]
        if not reds:
            return None
        r = max(reds, key=lambda iv: iv.length)
        pos = (r.start + r.end) / 2
    return pos % cycle


def cycle_position(program: SignalProgram, t: float, step_s: float = 0.1) -> float:
    """Cycle position (s) of the state read after the SUMO step that ends at time ``t``."""
    return round(t - program.offset - step_s, 6) % program.cycle_s  # rounded: 13.1 - 13 - 0.1 is -3e-15


def arrival_letter(program: SignalProgram, link_index: int, t: float, step_s: float = 0.1) -> str:
    """The link's state letter read at SUMO time ``t``."""
    pos = cycle_position(program, t, step_s)
    acc = 0.0
    for p in program.phases:
        acc += p.duration
        if pos < acc:
            return p.state[link_index] if link_index < len(p.state) else "O"
    return program.phases[-1].state[link_index]


def warmup_for(program: SignalProgram, link_index: int, timing: str, arrival_s: float, *, begin_s: float,
               base_warmup_s: float, step_s: float = 0.1) -> float | None:
    """The warm-up (s, >= base_warmup_s, < base + one cycle) that makes the ego, arriving
    ``arrival_s`` after its insertion, reach its stop line at ``timing``; None when the link
    has no such moment. Rounded to the step."""
    target = target_position(program, link_index, timing)
    if target is None:
        return None
    arrive = begin_s + base_warmup_s + INSERT_DELAY_STEPS * step_s + arrival_s
    shift = (target - cycle_position(program, arrive, step_s)) % program.cycle_s
    return round(round((base_warmup_s + shift) / step_s) * step_s, 6)
