"""Tracker + vehicle model: plausible motion, limits and lags hold, plans are followed."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sncosim.control import Command, VehicleState, step_vehicle, track
from sncosim.kinematics import KinematicLimits, rollout
from sncosim.types import EgoState, Trajectory, VehicleParams

VEH = VehicleParams()


def straight_plan(state: VehicleState, v: float, y_line: float = 0.0) -> Trajectory:
    """Along the line y = ``y_line`` at ``v`` m/s, from the ego's x (heading 0, curvature 0)."""
    n = 41
    s = np.zeros((n, 7))
    s[:, 0] = state.x + v * np.arange(n) * 0.1
    s[:, 1] = y_line
    s[:, 3] = v
    return Trajectory(state.time, 0.1, s)


def right_turn_plan(v: float, radius: float, t0: float = 0.0) -> Trajectory:
    """20 m straight north, then a quarter circle of ``radius`` m to the east, then straight,
    driven at ``v`` m/s from (0, 0); the plan starts ``t0`` s into it (exact heading, curvature)."""
    quarter = 0.5 * np.pi * radius
    s = np.zeros((41, 7))
    for i, arc in enumerate(v * (t0 + np.arange(41) * 0.1)):
        if arc <= 20.0:
            s[i, :3] = (0.0, arc, np.pi / 2)
        elif arc <= 20.0 + quarter:
            phi = (arc - 20.0) / radius
            s[i, :3] = (radius - radius * np.cos(phi), 20.0 + radius * np.sin(phi), np.pi / 2 - phi)
            s[i, 5] = -1.0 / radius
        else:
            s[i, :3] = (radius + arc - 20.0 - quarter, 20.0 + radius, 0.0)
    s[:, 3] = v
    return Trajectory(t0, 0.1, s)


def test_lateral_offset_converges_without_overshoot():
    """The ego 1 m beside a plan along a lane converges onto it (the feedback alone)."""
    st = VehicleState(0, 0, 1.0, 0, 12, 0, 0)
    ys = []
    for _ in range(100):
        st = step_vehicle(st, track(st, straight_plan(st, 12.0), VEH), 0.1, VEH)
        ys.append(st.y)
    assert abs(ys[-1]) < 0.05 and min(ys) > -0.05


def test_a_tight_turn_is_followed_without_cutting_the_corner():
    """The ego replans along a 7 m right turn at 7 m/s (a SUMO right turn at an urban junction):
    the executed rear axle stays within 8 cm of the planned path (the plan's curvature steps from
    0 to 1/7 m at the arc's start, which the steering lag cannot follow at once). Pure pursuit
    with a 5.6 m preview cut the corner by 0.30 m here and the ego's inner side hit the kerb."""
    v, radius = 7.0, 7.0
    plan = right_turn_plan(v, radius)
    st = VehicleState(0, 0.0, 0.0, math.pi / 2, v, 0, 0)
    worst = 0.0
    for k in range(70):
        plan = right_turn_plan(v, radius, t0=0.1 * k)
        st = step_vehicle(st, track(st, plan, VEH), 0.1, VEH)
        s = v * 0.1 * (k + 1)
        if 20.0 < s < 20.0 + 0.5 * np.pi * radius:  # on the arc: distance to the circle's centre
            worst = max(worst, abs(math.hypot(st.x - radius, st.y - 20.0) - radius))
    assert worst < 0.08


def test_speed_tracking_and_acceleration_lag():
    st = VehicleState(0, 0, 0, 0, 5.0, 0, 0)
    st1 = step_vehicle(st, Command(accel=2.0, steer=0.0), 0.1, VEH)
    assert 0.0 < st1.a < 2.0  # first-order lag: not there yet
    for _ in range(50):
        st = step_vehicle(st, track(st, straight_plan(st, 10.0), VEH), 0.1, VEH)
    assert abs(st.v - 10.0) < 0.3


def test_limits_hold_and_no_reversing():
    st = VehicleState(0, 0, 0, 0, 1.0, 0, 0)
    for _ in range(30):
        st = step_vehicle(st, Command(accel=-50.0, steer=2.0), 0.1, VEH)
        assert st.a >= -VEH.max_decel - 1e-9 and abs(st.steer) <= VEH.max_steer + 1e-9
    assert st.v == 0.0 and st.a == 0.0


def test_circle_radius_from_steering():
    st = VehicleState(0, 0, 0, 0, 5.0, 0, 0.2)
    pts = []
    for _ in range(200):
        st = step_vehicle(st, Command(accel=0.0, steer=0.2), 0.1, VEH)
        pts.append((st.x, st.y))
    pts = np.array(pts)
    radius = VEH.wheelbase / math.tan(0.2)
    centre = np.array([0.0, radius])
    assert np.allclose(np.hypot(*(pts - centre).T), radius, rtol=0.01)


def test_kinematic_rollout_closed_forms():
    lim = KinematicLimits.from_vehicle(VEH)
    # constant jerk from rest on a straight line: v = j t^2 / 2 (Euler: sum form), x = sum v dt
    traj = rollout(EgoState(0, 0, 0, 0, 0.0, 0.0), np.full(20, 1.0), np.zeros(20), 0.1, lim)
    a = np.arange(21) * 0.1
    assert np.allclose(traj.states[:, 4], np.minimum(a, lim.max_accel))
    assert np.allclose(traj.states[1:, 3], np.cumsum(traj.states[:-1, 4]) * 0.1)
    # constant curvature at constant speed: heading grows by kappa v dt per step
    traj = rollout(EgoState(0, 0, 0, 0, 5.0, 0.0), np.zeros(30), np.full(30, 0.05), 0.1, lim)
    assert np.allclose(np.diff(traj.states[:, 2]), 0.05 * 5.0 * 0.1)
    # clipping: curvature and jerk beyond the limits are clipped, speed never negative
    traj = rollout(EgoState(0, 0, 0, 0, 1.0, -3.0), np.full(30, -100.0), np.full(30, 5.0), 0.1, lim)
    assert np.all(np.abs(traj.states[:, 5]) <= lim.max_curvature + 1e-12)
    assert np.all(traj.states[:, 3] >= 0.0) and np.all(traj.states[:-1, 6] >= -lim.max_jerk - 1e-9)


def run_commands(st: VehicleState, accels, steer: float = 0.0, dt: float = 0.1) -> list[VehicleState]:
    out = [st]
    for acc in accels:
        out.append(step_vehicle(out[-1], Command(accel=float(acc), steer=steer), dt, VEH))
    return out


def test_step_command_respects_the_jerk_bound():
    """+2 -> -8 m/s^2 at once: the executed acceleration ramps at max_jerk (10 m/s^3), reaching
    -8 only after (2 + 8) / 10 = 1 s; the jerk column is exactly the finite difference of a."""
    states = run_commands(VehicleState(0, 0, 0, 0, 15.0, 2.0, 0), [-8.0] * 15)
    a = np.array([s.a for s in states])
    jerk = np.array([s.jerk for s in states[1:]])
    assert np.all(np.abs(jerk) <= VEH.max_jerk + 1e-9)
    assert np.allclose(jerk, np.diff(a) / 0.1)
    assert a[9] > -8.0 + 0.5  # 0.9 s in: still ramping
    assert a[-1] == pytest.approx(-8.0, abs=0.05)  # the lag's tail: reached within 1.5 s
    assert jerk.min() == pytest.approx(-VEH.max_jerk)  # the bound, not the lag, sets the pace


def test_braking_to_rest_releases_the_brakes_without_a_jolt():
    """Full braking to a stop: the deceleration is 0 when the speed reaches 0, jerk within the
    bound all the way, the car never reverses and stays at rest with a = 0."""
    states = run_commands(VehicleState(0, 0, 0, 0, 10.0, 0.0, 0), [-8.0] * 40)
    v = np.array([s.v for s in states])
    a = np.array([s.a for s in states])
    jerk = np.array([s.jerk for s in states[1:]])
    assert np.all(np.abs(jerk) <= VEH.max_jerk + 1e-9)
    assert np.all(v >= 0.0) and v[-1] == 0.0 and a[-1] == 0.0
    stop = int(np.argmax(v == 0.0))
    assert a[stop] > -VEH.max_jerk * 0.1  # the last step before rest released the brakes
    assert a.min() < -7.5  # and it did brake hard before that


@given(
    v0=st.floats(0.0, 20.0), a0=st.floats(-8.0, 3.0),
    accels=st.lists(st.floats(-60.0, 60.0), min_size=1, max_size=40),
)
@settings(max_examples=200, deadline=None)
def test_executed_jerk_never_exceeds_the_bound(v0, a0, accels):
    """Whatever the commands (and a start outside the release envelope), |jerk| <= max_jerk."""
    states = run_commands(VehicleState(0, 0, 0, 0, v0, a0, 0), accels)
    jerk = np.array([s.jerk for s in states[1:]])
    assert np.all(np.abs(jerk) <= VEH.max_jerk + 1e-9)
    assert all(s.v >= 0.0 for s in states)


def braking_plan(state: VehicleState, jerk: float, floor: float) -> Trajectory:
    """A straight plan from ``state`` whose acceleration ramps at ``jerk`` (m/s^3) down to ``floor``
    (m/s^2) and holds it until rest: what a comfort-stop candidate asks for."""
    n, dt = 41, 0.1
    s = np.zeros((n, 7))
    x, v, a = state.x, state.v, state.a
    for k in range(n):
        s[k, 0], s[k, 3], s[k, 4] = x, v, a if v > 0 else 0.0
        s[k, 5] = jerk if a > floor and v > 0 else 0.0
        a_next = max(a + jerk * dt, floor)
        x += v * dt + 0.5 * a * dt * dt
        v = max(v + a * dt, 0.0)
        a = a_next
    return Trajectory(state.time, dt, s)


@pytest.mark.parametrize("jerk", [-2.0, -4.13])
def test_replanned_braking_executes_the_planned_jerk(jerk):
    """Replanning a smooth stop from the executed state every step (as the fallback does) executes
    the plan's jerk, not an overshoot of it: the tracker inverts the actuator lag instead of
    commanding the acceleration a lag ahead (that executed 1.2-1.5x the planned jerk and turned a
    4.13 m/s^3 candidate into discomfort braking below -5)."""
    st = VehicleState(0, 0, 0, 0, 12.0, 0, 0)
    jerks = []
    for _ in range(20):
        st = step_vehicle(st, track(st, braking_plan(st, jerk, -3.0), VEH, 0.1), 0.1, VEH)
        jerks.append(st.jerk)
    assert min(jerks) >= 1.05 * jerk  # within 5 % of the plan's jerk
    assert min(jerks) <= 0.9 * jerk  # and it does brake as planned
    assert abs(st.a + 3.0) < 0.1  # reaches the planned deceleration
