"""Frozen dataclasses shared by every part of sncosim.

Conventions (everywhere in the package):
- SI units: metres, seconds, radians, m/s, m/s^2, m/s^3, 1/m.
- World frame: SUMO's network coordinates (x east, y north), heading ``theta`` in radians
  counter-clockwise from +x (the mathematical convention; SUMO's navigational degrees are
  converted only inside ``sncosim.sumo``).
- The ego pose is the **rear-axle centre** (as in the paper); agent poses are **box centres**.
- Arrays are numpy ``float64`` unless stated; shapes are documented on each field.

Nothing here imports libsumo: planners, the fallback and the metrics see only these types.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

import numpy as np

# Column indices of a trajectory / ego state row: x, y, theta, v, a, kappa, jerk.
X, Y, THETA, V, A, KAPPA, JERK = range(7)
STATE_COLUMNS = ("x", "y", "theta", "v", "a", "kappa", "jerk")


class AgentKind(str, Enum):
    """Kinds of traffic participants, as the planner and the metrics see them."""

    CAR = "car"
    BUS = "bus"
    TRUCK = "truck"
    CYCLIST = "cyclist"
    MOTORCYCLE = "motorcycle"
    PEDESTRIAN = "pedestrian"


@dataclass(frozen=True)
class VehicleParams:
    """Ego vehicle geometry and physical limits.

    Rear-axle reference: the front bumper is ``length - rear_overhang`` ahead of the rear axle.
    Defaults: a mid-size sedan (Lincoln MKZ-like: wheelbase 2.85 m, steering 29.4 deg, Apollo).
    """

    length: float = 4.8  # m
    width: float = 1.9  # m
    wheelbase: float = 2.85  # m
    rear_overhang: float = 1.0  # m, rear bumper to rear axle
    max_steer: float = 0.513  # rad (29.4 deg road-wheel angle, Apollo MKZ)
    max_accel: float = 3.0  # m/s^2
    max_decel: float = 8.0  # m/s^2 (positive number; emergency braking on dry asphalt)
    max_jerk: float = 10.0  # m/s^3, magnitude
    max_speed: float = 25.0  # m/s
    accel_lag: float = 0.2  # s, first-order lag of the acceleration actuator (nuPlan)
    steer_lag: float = 0.05  # s, first-order lag of the steering actuator (nuPlan)

    @property
    def front_from_rear_axle(self) -> float:
        """Distance rear axle -> front bumper (m)."""
        return self.length - self.rear_overhang

    @property
    def center_from_rear_axle(self) -> float:
        """Distance rear axle -> box centre (m)."""
        return self.length / 2.0 - self.rear_overhang

    @property
    def max_curvature(self) -> float:
        """Largest curvature the steering allows (1/m)."""
        return float(np.tan(self.max_steer) / self.wheelbase)


@dataclass(frozen=True)
class EgoState:
    """Ego state at one instant; pose at the rear axle."""

    time: float  # s, simulation time
    x: float  # m
    y: float  # m
    theta: float  # rad
    v: float  # m/s
    a: float = 0.0  # m/s^2
    kappa: float = 0.0  # 1/m
    jerk: float = 0.0  # m/s^3

    def as_row(self) -> np.ndarray:
        """The state as a (7,) row in STATE_COLUMNS order."""
        return np.array([self.x, self.y, self.theta, self.v, self.a, self.kappa, self.jerk])


PLAN_DT_S = 0.1  # s between the states of every planned trajectory
PLAN_HORIZON_STEPS = 40  # 4.0 s horizon (the paper's ADE goes to 4 s)


@dataclass(frozen=True)
class Trajectory:
    """A planned or executed trajectory: ``states`` (T, 7) at fixed ``dt`` (s).

    Row 0 is the state at ``t0`` (s); columns are STATE_COLUMNS (rear-axle pose).
    """

    t0: float
    dt: float
    states: np.ndarray

    def __post_init__(self) -> None:
        if self.states.ndim != 2 or self.states.shape[1] != 7:
            raise ValueError(f"Trajectory.states must be (T, 7), got {self.states.shape}")

    @property
    def xy(self) -> np.ndarray:
        return self.states[:, :2]

    @property
    def times(self) -> np.ndarray:
        return self.t0 + self.dt * np.arange(len(self.states))

    def __len__(self) -> int:
        return len(self.states)


@dataclass(frozen=True)
class AgentTrack:
    """One other traffic participant: current box and short history.

    ``history`` is (H, 4) of x, y, theta, v, oldest first, ending with the current state,
    sampled at the observation step. Pose is the box centre.
    """

    id: str
    kind: AgentKind
    x: float
    y: float
    theta: float
    v: float
    a: float
    length: float
    width: float
    lane_id: str
    history: np.ndarray
    stopped_for_s: float = 0.0  # s the agent has been (nearly) at rest


@dataclass(frozen=True)
class Lane:
    """One lane of the road map (an Observation lists the map's lanes near the ego).

    ``centerline`` (N, 2) m; ``width`` m; ``speed_limit`` m/s; ``index`` 0 = rightmost lane of
    its edge; ``length`` m as the network states it (may differ from the centre line's).
    """

    id: str
    edge_id: str
    index: int
    centerline: np.ndarray
    width: float
    speed_limit: float
    allows_car: bool
    is_internal: bool
    length: float


@dataclass(frozen=True)
class Crosswalk:
    """A pedestrian crossing: ``polygon`` (N, 2) outline; pedestrians currently on it."""

    id: str
    polygon: np.ndarray
    pedestrians: tuple[str, ...] = ()


@dataclass(frozen=True)
class LinkAhead:
    """One upcoming connection on the ego's route, as SUMO reports it.

    ``state`` is SUMO's link letter (G g r u y Y s w = M m o O, see docs/sumo.md);
    ``distance`` is metres from the ego's front bumper to the stop line (end of ``from_lane``).
    ``stop_line`` is (2, 2): the two end points of the stop line across ``from_lane``.
    ``foes`` are ids of vehicles that SUMO says the ego must yield to (or that conflict) here.
    """

    from_lane: str
    to_lane: str
    via_lane: str
    state: str
    distance: float
    has_priority: bool
    tls_id: str
    stop_line: np.ndarray
    junction_id: str = ""
    foes: tuple[str, ...] = ()


@dataclass(frozen=True)
class JunctionFoe:
    """A vehicle whose path conflicts with the ego's in an upcoming junction (SUMO's view).

    Distances (m) are to the conflict point; ``ego_must_yield`` is SUMO's right-of-way answer.
    """

    foe_id: str
    ego_distance: float
    foe_distance: float
    ego_exit_distance: float
    foe_exit_distance: float
    ego_must_yield: bool


@dataclass(frozen=True)
class Route:
    """The ego's route: edge ids and the centre line (N, 2) of its lanes with arc length (N,)."""

    edges: tuple[str, ...]
    centerline: np.ndarray
    arclength: np.ndarray
    lane_ids: tuple[str, ...] = ()

    def covers(self, lane: Lane) -> bool:
        """True when ``lane`` is one of the route's lanes or lies on one of its edges."""
        return lane.id in self.lane_ids or lane.edge_id in self.edges


@dataclass(frozen=True)
class Observation:
    """Everything a planner may use at one step, and nothing simulator-specific."""

    time: float  # s
    ego: EgoState
    ego_history: np.ndarray  # (H, 5): time, x, y, theta, v; oldest first, ends at `ego`
    agents: tuple[AgentTrack, ...]
    lanes: tuple[Lane, ...]
    crosswalks: tuple[Crosswalk, ...]
    links_ahead: tuple[LinkAhead, ...]
    junction_foes: tuple[JunctionFoe, ...]
    route: Route
    route_progress: float  # m, arc length of the ego's rear axle along route.centerline
    ego_lane_id: str
    speed_limit: float  # m/s of the ego's current lane
    vehicle: VehicleParams = field(default_factory=VehicleParams)
    # traffic-light id -> SUMO's live link letters (one per link index) of the signals in the network:
    # what the fallback's yielding reads for the foes' links (a permissive 'g' yields to a 'G' foe)
    tls_states: dict[str, str] = field(default_factory=dict)

    @property
    def static_obstacles(self) -> tuple[AgentTrack, ...]:
        """Vehicles at rest for at least 2 s (parked, broken down, queued at length)."""
        return tuple(a for a in self.agents if a.stopped_for_s >= 2.0 and a.kind != AgentKind.PEDESTRIAN)


@dataclass(frozen=True)
class Decision:
    """What the fallback layer decided at one step.

    ``label`` is 'feasible' (the proposal runs), 'fallback' (a candidate replaced it) or
    'emergency' (no candidate was feasible; the least harmful stop runs, or, inside a junction where
    every stop would be hit, a move that clears the foe's path: fallback.decide stage 6b).
    ``failed_checks`` names every check the proposal failed (the causes of the paper's Fig. 6).
    """

    label: str
    failed_checks: tuple[str, ...]
    executed: Trajectory
    proposal: Trajectory
    # '' or a family of fallback.candidates ('speed_keeping', ..., 'proposal_path', 'emergency_stop')
    candidate_family: str = ""
    # stage 7: a comfortable stop runs while the harsh braking chosen waits one step for confirmation
    confirming: bool = False


@dataclass(frozen=True)
class AgentTable:
    """Every agent box at every logged step, as flat columns of equal length M.

    ``step`` indexes EpisodeLog.times; poses are box centres; ``kind`` holds AgentKind values.
    """

    step: np.ndarray  # (M,) int
    id: np.ndarray  # (M,) str
    kind: np.ndarray  # (M,) str
    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    length: np.ndarray
    width: np.ndarray
    v: np.ndarray

    @staticmethod
    def empty() -> AgentTable:
        f = np.zeros(0)
        none = np.zeros(0, dtype=object)
        return AgentTable(np.zeros(0, dtype=int), none, none, f, f, f, f, f, f)


@dataclass(frozen=True)
class EpisodeLog:
    """One closed-loop scene, step by step: what the metrics and the reports read.

    ``ego`` is (N, 7) rear-axle states at ``times`` (N,). ``reference_ego`` is the logged
    (expert) ego of the same scene at the same times, (N, 7), NaN where the log had ended.
    ``route_centerline`` is (R, 2). ``decisions`` has one entry per step when a fallback ran.
    ``drivable_area`` is a shapely geometry (road surface incl. junctions) or None.
    ``route_lanes`` holds the centre lines (K, 2) of every car lane of the route's edges and of
    the junction lanes between them (empty: only ``route_centerline`` is known).
    """

    scene_id: str
    planner: str
    seed: int
    dt: float
    times: np.ndarray
    ego: np.ndarray
    vehicle: VehicleParams
    agents: AgentTable
    route_centerline: np.ndarray
    reference_ego: np.ndarray | None = None
    decisions: tuple[Decision | None, ...] = ()
    drivable_area: object | None = None
    sumo_collisions: tuple[tuple[float, str], ...] = ()  # (time, other id) SUMO reported for the ego
    route_lanes: tuple[np.ndarray, ...] = ()
    # what the scene's adversaries did: (time s, kind, actor id, action, acted) (sncosim/sumo/adversaries)
    adversary_events: tuple[tuple[float, str, str, str, bool], ...] = ()
