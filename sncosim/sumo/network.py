"""A SUMO network (.net.xml) read with sumolib into a simulator-neutral RoadMap.

The only module that imports sumolib. The RoadMap is built once per network (cached per path
and process) and holds no simulator state.
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
from shapely.geometry import LineString

from sncosim.roadmap import Connection, RoadMap, assemble_roadmap
from sncosim.types import Lane

CAR_CLASS = "passenger"  # the SUMO vehicle class whose lanes are car lanes
NON_ROAD_JUNCTION_TYPES = ("dead_end",)  # junction shapes left out of the drivable area


class NetworkError(ValueError):
    """A network file that sumolib cannot read (one line naming the file)."""


def _shape(obj) -> np.ndarray:
    return np.asarray([p[:2] for p in obj.getShape()], dtype=float)


@functools.lru_cache(maxsize=8)
def load_roadmap(net_path: str) -> RoadMap:
    """Read a .net.xml into a RoadMap (cached per path within a process)."""
    import sumolib

    path = Path(net_path)
    if not path.is_file():
        raise FileNotFoundError(f"{net_path}: network file not found")
    try:
        return _read_roadmap(path, sumolib.net.readNet(str(path), withInternal=True, withPedestrianConnections=True))
    except Exception as e:  # noqa: BLE001 - SAX, value, key and GEOS errors of a file that is no SUMO network
        first = (str(e).strip().splitlines() or [type(e).__name__])[0]
        raise NetworkError(f"{net_path}: not a readable SUMO network ({type(e).__name__}: {first[:200]})") from None


def _read_roadmap(path: Path, net) -> RoadMap:
    """The RoadMap of a network sumolib has read."""
    lanes: dict[str, Lane] = {}
    conns: dict[str, list[Connection]] = {}
    edge_lanes: dict[str, tuple[str, ...]] = {}
    crosswalks: dict[str, np.ndarray] = {}
    edge_to_node: dict[str, str] = {}
    edge_from_node: dict[str, str] = {}
    for edge in net.getEdges(withInternal=True):
        fn = edge.getFunction()
        if fn == "crossing":
            for lane in edge.getLanes():
                crosswalks[lane.getID()] = np.asarray(
                    LineString(_shape(lane)).buffer(lane.getWidth() / 2, cap_style="flat").exterior.coords
                )
            continue
        if fn == "walkingarea":
            continue
        edge_lanes[edge.getID()] = tuple(lane.getID() for lane in edge.getLanes())
        if fn != "internal":
            edge_to_node[edge.getID()] = edge.getToNode().getID()
            edge_from_node[edge.getID()] = edge.getFromNode().getID()
        for lane in edge.getLanes():
            lanes[lane.getID()] = Lane(
                id=lane.getID(),
                edge_id=edge.getID(),
                index=lane.getIndex(),
                centerline=_shape(lane),
                width=float(lane.getWidth()),
                speed_limit=float(lane.getSpeed()),
                allows_car=lane.allows(CAR_CLASS),
                is_internal=fn == "internal",
                length=float(lane.getLength()),
            )
            for c in lane.getOutgoing():
                conns.setdefault(lane.getID(), []).append(
                    Connection(
                        from_lane=lane.getID(),
                        to_lane=c.getToLane().getID(),
                        via=c.getViaLaneID() or "",
                        tls_id=c.getTLSID() or "",
                        link_index=int(c.getTLLinkIndex()),
                        direction=c.getDirection(),
                        state=c.getState(),
                    )
                )
    junctions: dict[str, np.ndarray] = {}
    road_junctions: list[str] = []
    for node in net.getNodes():
        shape = node.getShape()
        if len(shape) >= 3:
            junctions[node.getID()] = np.asarray([p[:2] for p in shape])
            if node.getType() not in NON_ROAD_JUNCTION_TYPES:
                road_junctions.append(node.getID())
    return assemble_roadmap(
        path=str(path),
        lanes=lanes,
        connections={k: tuple(v) for k, v in conns.items()},
        crosswalks=crosswalks,
        junction_shapes=junctions,
        road_junctions=tuple(road_junctions),
        edge_lanes=edge_lanes,
        edge_to_node=edge_to_node,
        edge_from_node=edge_from_node,
    )
