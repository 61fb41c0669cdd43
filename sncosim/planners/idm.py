"""'idm': an in-house lane-following planner with the Intelligent Driver Model.

Follows the route centre line; longitudinal speed from IDM against the nearest obstacle ahead:
the leading agent in the ego's corridor, or a virtual stopped car at the stop line of a red /
yellow (when stoppable) / stop-sign / yield-with-foes link. Plans 4 s at 0.1 s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sncosim.geometry import interpolate_polyline, project_to_polyline
from sncosim.planners.base import PLAN_DT_S, PLAN_HORIZON_STEPS, PlannerInit, PlannerOutput
from sncosim.types import AgentKind, Observation, Trajectory


@dataclass(frozen=True)
class IDMParams:
    """IDM parameters (Treiber et al. 2000; 'comfortable' values)."""

    time_headway_s: float = 1.5
    min_gap_m: float = 2.5
    max_accel: float = 1.5  # m/s^2
    comfort_decel: float = 2.0  # m/s^2
    exponent: float = 4.0
    stop_line_margin_m: float = 1.0  # stop this far before the line
    yellow_stop_decel: float = 3.0  # m/s^2: stop at yellow if it needs no more than this
    stop_sign_wait_s: float = 1.0  # s at rest before a stop line counts as obeyed
    corridor_margin_m: float = 0.3  # m added to half widths when looking for a leader
    preview_min_m: float = 5.0  # m: shortest look-ahead of the path-following rollout
    preview_time_s: float = 1.0  # s: look-ahead grows with speed
    max_curvature_rate: float = 0.14  # 1/(m s): dkappa/dt, under the actuator's 0.153 (fallback limits)
    max_steering_jerk: float = 1.8  # 1/s^2: dkappa/dt * v, under the comfort bound 1.93 (fallback limits)
    obey_signals: bool = True  # False: an 'idm' that ignores red lights (fallback stress test)
    comfort_jerk: float = 2.5  # m/s^3: acceleration changes at most this fast in ordinary driving
    critical_decel: float = 4.0  # m/s^2: IDM braking beyond this is an emergency (jerk limit lifted)
    max_lateral_accel: float = 2.0  # m/s^2 in curves (comfortable; nuPlan comfort bound is 4.89)
    curve_decel: float = 1.5  # m/s^2 used to slow down ahead of a curve


class IDMPlanner:
    """Lane-following IDM on the route; stops for red lights, stop lines and leaders."""

    def __init__(self, params: IDMParams | None = None, name: str = "idm") -> None:
        self.params = params or IDMParams()
        self.name = name

    def initialize(self, init: PlannerInit) -> None:
        self._route = init.route
        self._vehicle = init.vehicle
        self._stopped_at: dict[str, float] = {}  # stop line id -> time the ego came to rest there
        self._committed: set[str] = set()  # links entered on yellow that could not be stopped for
        self._path_s, self._path_xy = _dense_path(init.route.centerline, init.route.arclength)
        self._max_kappa = init.vehicle.max_curvature
        self._curve_s, self._curve_v = curve_speed_envelope(
            init.route.centerline, init.route.arclength, self.params.max_lateral_accel, self.params.curve_decel
        )

    # -- obstacles ahead, as (gap from front bumper along the route (m), speed (m/s))
    def _leader(self, obs: Observation) -> tuple[float, float] | None:
        route = obs.route
        veh = obs.vehicle
        front_s = obs.route_progress + veh.front_from_rear_axle
        best = None
        agents = [a for a in obs.agents if a.kind != AgentKind.PEDESTRIAN]
        if not agents:
            return None
        xy = np.array([[a.x, a.y] for a in agents])
        s, d, _ = project_to_polyline(xy, route.centerline, route.arclength)
        for a, sa, da in zip(agents, s, d):
            half = a.width / 2.0 + veh.width / 2.0 + self.params.corridor_margin_m
            if abs(da) > half:
                continue
            rear = sa - a.length / 2.0
            gap = rear - front_s
            if gap < -a.length / 2.0 or sa - obs.route_progress > 80.0:
                continue
            _, heading = interpolate_polyline(route.centerline, route.arclength, np.array([sa]))
            v_along = a.v * float(np.cos(a.theta - heading[0]))
            if best is None or gap < best[0]:
                best = (max(gap, 0.0), max(v_along, 0.0))
        return best

    def _stop_target(self, obs: Observation) -> float | None:
        """Gap (m, front bumper → stop point) to a line the ego must stop at, or None."""
        if not self.params.obey_signals:
            return None
        p = self.params
        v = obs.ego.v
        for link in obs.links_ahead:
            gap = link.distance - p.stop_line_margin_m
            key = link.from_lane
            st = link.state
            if st in "ru":
                if key in self._committed and v * v / (2.0 * max(gap, 0.1)) > p.critical_decel:
                    continue  # went on yellow and can no longer stop: clear the junction
                return gap
            if st in "yY":
                if v * v / (2.0 * max(gap, 0.1)) <= p.yellow_stop_decel:
                    return gap
                self._committed.add(key)
                continue
            if st in "sw":
                t0 = self._stopped_at.get(key)
                if t0 is None and v < 0.1 and gap < 3.0:
                    self._stopped_at[key] = obs.time
                    t0 = obs.time
                waited = t0 is not None and obs.time - t0 >= p.stop_sign_wait_s
                if not waited or link.foes:
                    return gap
                continue
            if st in "gm=o" and link.foes:
                return gap
        return None

    def plan(self, observation: Observation) -> PlannerOutput:
        obs = observation
        p = self.params
        dt, n = PLAN_DT_S, PLAN_HORIZON_STEPS
        v0 = max(obs.speed_limit, 1.0)
        leader = self._leader(obs)
        stop = self._stop_target(obs)
        obstacles = []
        if leader is not None:
            obstacles.append(leader)
        if stop is not None:
            obstacles.append((max(stop, 0.0), 0.0))
        s = obs.route_progress
        v = obs.ego.v
        a_prev = obs.ego.a
        ss, vs, accs = [s], [v], [a_prev]
        travelled = 0.0
        brake_term = 2.0 * math.sqrt(p.max_accel * p.comfort_decel)
        for k in range(n):
            v_des = min(v0, float(np.interp(s + travelled, self._curve_s, self._curve_v)))
            acc = p.max_accel * (1.0 - (v / max(v_des, 0.5)) ** p.exponent)
            for gap0, v_lead in obstacles:
                gap = gap0 + v_lead * k * dt - travelled
                dv = v - v_lead
                s_star = p.min_gap_m + max(0.0, v * p.time_headway_s + v * dv / brake_term)
                acc -= p.max_accel * (s_star / max(gap, 0.1)) ** 2
            acc = min(max(acc, -obs.vehicle.max_decel), p.max_accel)
            if acc > -p.critical_decel:  # comfortable: limit the jerk; emergencies brake at once
                step = p.comfort_jerk * dt
                acc = min(max(acc, a_prev - step), a_prev + step)
            v_next = max(v + acc * dt, 0.0)
            acc = (v_next - v) / dt
            a_prev = acc
            travelled += (v + v_next) / 2.0 * dt
            v = v_next
            ss.append(s + travelled)
            vs.append(v)
            accs.append(acc)
        ss, vs, accs = np.array(ss), np.array(vs), np.array(accs)
        accs[0] = obs.ego.a
        states = self._steer_along_route(obs, vs, accs, dt)
        states[:-1, 6] = np.diff(accs) / dt
        return PlannerOutput(Trajectory(obs.time, dt, states))


    def _steer_along_route(self, obs: Observation, vs: np.ndarray, accs: np.ndarray, dt: float) -> np.ndarray:
        """Roll the unicycle forward along the speed profile, steering by pure pursuit towards
        the route centre line with the curvature rate-limited from the ego's current curvature,
        so the plan starts at the ego's state and stays within the actuator's limits."""
        p = self.params
        n = len(vs) - 1
        x, y, th = obs.ego.x, obs.ego.y, obs.ego.theta
        kappa = float(obs.ego.kappa)
        s_now = obs.route_progress
        grid, xy = self._path_s, self._path_xy
        step_m = grid[1] - grid[0]
        last = len(grid) - 1
        out = np.zeros((n + 1, 7))
        travelled = 0.0
        for k in range(n + 1):
            v = float(vs[k])
            look = max(p.preview_min_m, p.preview_time_s * v)
            j = min(int((s_now + travelled + look) / step_m), last)
            dx, dy = xy[j, 0] - x, xy[j, 1] - y
            lat = -math.sin(th) * dx + math.cos(th) * dy
            want = 2.0 * lat / max(dx * dx + dy * dy, 1e-6)
            rate = min(p.max_curvature_rate, p.max_steering_jerk / max(v, 1.0)) * dt
            if k > 0:
                kappa = min(max(want, kappa - rate), kappa + rate)
                kappa = min(max(kappa, -self._max_kappa), self._max_kappa)
            out[k, :6] = (x, y, th, v, accs[k], kappa)
            x += v * math.cos(th) * dt
            y += v * math.sin(th) * dt
            th += kappa * v * dt
            travelled += v * dt
        return out


def _dense_path(line: np.ndarray, arclength: np.ndarray, step: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """The route centre line resampled every ``step`` m (plus 50 m straight beyond its end)."""
    grid = np.arange(0.0, float(arclength[-1]) + 50.0, step)
    pts, _ = interpolate_polyline(line, arclength, grid)
    return grid, pts


CURVE_GRID_M = 1.0  # m between samples of the route's curvature
CURVE_SMOOTH_M = 7  # samples averaged when estimating curvature


def curve_speed_envelope(line: np.ndarray, arclength: np.ndarray, lat_accel: float, decel: float):
    """Highest speed (m/s) at each metre of the route so that v^2 |kappa| <= lat_accel in every
    curve and curves are approached braking at most ``decel``. Returns (s grid (M,), v (M,))."""
    length = float(arclength[-1])
    grid = np.arange(0.0, length + CURVE_GRID_M, CURVE_GRID_M)
    if len(grid) < 3:
        return grid, np.full(len(grid), 1e3)
    pts, _ = interpolate_polyline(line, arclength, grid)
    heading = np.unwrap(np.arctan2(*np.gradient(pts, axis=0).T[::-1]))
    kappa = np.abs(np.gradient(heading, CURVE_GRID_M))
    kernel = np.ones(CURVE_SMOOTH_M) / CURVE_SMOOTH_M
    kappa = np.convolve(kappa, kernel, mode="same")
    v = np.sqrt(lat_accel / np.maximum(kappa, 1e-4))
    for i in range(len(v) - 2, -1, -1):  # braking envelope ahead of each curve
        v[i] = min(v[i], np.sqrt(v[i + 1] ** 2 + 2.0 * decel * CURVE_GRID_M))
    return grid, v
