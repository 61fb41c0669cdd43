"""Demonstrations straight from SUMO: SUMO drives everything, every step is read as a RawFrame.

The recording loop's libsumo side; ``sncosim.ml.record`` turns the result into dataset shards.
"""

from __future__ import annotations

from dataclasses import dataclass

from sncosim.sumo.observe import FrameReader, RawFrame
from sncosim.sumo.session import SumoConfig, SumoSession


@dataclass(frozen=True)
class Recording:
    """The frames of one recorded run (one per step) and the route (edge ids) of every vehicle
    that was on the road when recording began or departed during it."""

    frames: tuple[RawFrame, ...]
    routes: dict[str, tuple[str, ...]]


def record_frames(config: SumoConfig, start_s: float, n_steps: int) -> Recording:
    """Run SUMO alone until ``start_s`` (s), then step ``n_steps`` times and read every frame."""
    import libsumo as ls

    routes: dict[str, tuple[str, ...]] = {}
    frames: list[RawFrame] = []
    with SumoSession(config) as sim:
        while sim.time < start_s - 1e-6:
            sim.step()
        for vid in ls.vehicle.getIDList():
            routes[vid] = tuple(ls.vehicle.getRoute(vid))
        reader = FrameReader()
        for _ in range(n_steps):
            sim.step()
            for vid in ls.simulation.getDepartedIDList():
                routes[vid] = tuple(ls.vehicle.getRoute(vid))
            frames.append(reader.read())
    return Recording(frames=tuple(frames), routes=routes)
