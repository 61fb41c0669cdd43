"""Safety net for refactors: scene 0 of every shipped scenario x every planner gives the results
row (all but wall-clock columns) and the trace/plans content stored in tests/data/golden.json.

A change meant to alter behaviour refreshes the file deliberately (``python -m tests.golden --refresh``)
and says so in its commit."""

import json

import pytest

from tests.golden import GOLDEN_FILE, PLANNERS, SCENARIOS, golden_cell

GOLDEN = json.loads(GOLDEN_FILE.read_text())


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_same_seed_same_results_as_golden(scenario, tmp_path):
    for planner in PLANNERS:
        got = golden_cell(scenario, planner, tmp_path)
        want = GOLDEN[f"{scenario}/{planner}"]
        diff = {k: (want.get(k), got.get(k)) for k in set(want) | set(got) if want.get(k) != got.get(k)}
        assert not diff, f"{scenario}/{planner} differs from the golden run: {diff}"
