"""Signal programs (``<tlLogic>``) of a SUMO network and its additional files, read offline.

SUMO runs, for each traffic light, the program loaded last (the network's, replaced by one of the
same id in an additional file, as Bologna's ``acosta_tls.add.xml`` does). Only the XML is read
here (no simulation); ``sncosim.stress`` times the ego's arrival against these programs.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

__all__ = ["Phase", "SignalProgram", "read_programs"]


@dataclass(frozen=True)
class Phase:
    """One phase: ``duration`` s and one state letter per link index."""

    duration: float
    state: str


@dataclass(frozen=True)
class SignalProgram:
    """The program SUMO runs for traffic light ``tls_id``: ``type`` static | actuated | ...,
    ``offset`` s (SUMO starts phase 0 at time ``offset``; measured with SUMO 1.28, see
    tests/test_stress_timing.py)."""

    tls_id: str
    program_id: str
    type: str
    offset: float
    phases: tuple[Phase, ...]

    @property
    def cycle_s(self) -> float:
        """Cycle length (s)."""
        return float(sum(p.duration for p in self.phases))


def read_programs(net: str | Path, additional_files: tuple[str | Path, ...] = ()) -> dict[str, SignalProgram]:
    """tls id -> the program SUMO will run (the last ``<tlLogic>`` of each id in load order:
    the network, then the additional files in order). Raises OSError / ParseError for bad files."""
    out: dict[str, SignalProgram] = {}
    for path in (net, *additional_files):
        for _, el in ET.iterparse(str(path), events=("end",)):
            if el.tag != "tlLogic":
                continue
            phases = tuple(Phase(float(p.get("duration", "0")), p.get("state", "")) for p in el.iter("phase"))
            if phases and sum(p.duration for p in phases) > 0:
                out[el.get("id", "")] = SignalProgram(
                    tls_id=el.get("id", ""), program_id=el.get("programID", ""), type=el.get("type", "static"),
                    offset=float(el.get("offset", "0") or 0), phases=phases)
            el.clear()
    return out
