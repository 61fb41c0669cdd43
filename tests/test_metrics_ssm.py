"""Crossing encounters against SUMO's own SSM device (real SUMO): our crossing TTC is SSM's.

Following encounters (TTC, SGAP, TGAP) are compared in tests/test_sumo_coupling.py."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from sncosim.metrics.footprints import CROSSING, agent_encounters
from sncosim.runner.episode import run_episode
from sncosim.scenario import load_scenes
from tests.test_sumo_coupling import RoutePlanner

pytest.importorskip("libsumo")

ROOT = Path(__file__).resolve().parent.parent
# MSDevice_SSM::EncounterType: CROSSING_LEADER, CROSSING_FOLLOWER, EGO_ / FOE_ENTERED_CONFLICT_AREA
SSM_CROSSING_TYPES = {"10", "11", "12", "13"}
SSM_STEP_ALIGNMENT_S = 0.1  # SSM's record at t describes the state read after the step ending at t + 0.1


def _ssm_crossings(path: Path) -> list[tuple[float, str, float]]:
    """(time, foe id, TTC) of every crossing-type record of SSM's conflicts with a TTC value."""
    out = []
    for conflict in ET.parse(path).getroot().iter("conflict"):
        spans = {c.tag: c.attrib.get("values", "").split() for c in conflict}
        for t, kind, value in zip(spans["timeSpan"], spans["typeSpan"], spans["TTCSpan"]):
            if kind in SSM_CROSSING_TYPES and value != "NA":
                out.append((float(t), conflict.get("foe"), float(value)))
    return out


def test_crossing_ttc_agrees_with_sumo_ssm(tmp_path):
    # the ego drives the spine from E at a constant 11 m/s through the all-way stop J_allway without
    # stopping, across the side streets' traffic (with the sublane model, scene 12 is the one of the
    # scenario where SSM logs enough crossing encounters with foes in our 60 m log radius)
    sc = replace(load_scenes(ROOT / "scenarios" / "unsignalized.toml")[12], duration_s=20.0)
    assert sc.ego_route[0] == "E_A"
    ssm = tmp_path / "ssm.xml"
    ep = run_episode(sc, RoutePlanner(lambda t, v: 11.0, name="no-yield"), ssm_file=str(ssm))
    log = ep.log
    enc = agent_encounters(log)
    step = np.asarray(log.agents.step, dtype=int)
    ids = np.asarray(log.agents.id, dtype=object).astype(str)
    row = {(int(k), i): r for r, (k, i) in enumerate(zip(step, ids))}
    t2k = {round(float(t), 1): k for k, t in enumerate(log.times)}
    seen, classified, errs = 0, 0, []
    for t, foe, ttc in _ssm_crossings(ssm):
        k = t2k.get(round(t + SSM_STEP_ALIGNMENT_S, 1))
        r = row.get((k, foe)) if k is not None else None
        if r is None:  # the foe is beyond the logged radius
            continue
        seen += 1
        if enc.kind[r] == CROSSING:
            classified += 1
            if np.isfinite(enc.ttc[r]):
                errs.append(abs(enc.ttc[r] - ttc) / ttc)
    assert seen >= 5, "SSM saw too few crossing encounters with logged foes"
    assert classified / seen >= 0.8, (classified, seen)
    assert len(errs) >= 5
    assert np.median(errs) < 0.1, sorted(errs)
