"""Property-based: generated scenario and matrix files, TOML bytes and option values are either
accepted or refused with one line `FILE: key: problem` (ConfigError) — never another exception.
Only the cheap paths (parsing, validation, scene and cell expansion) run here, plus a couple of
accepted files that run a 1 s scene."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sncosim import config
from sncosim.config import ConfigError, read_toml
from sncosim.runner.matrix import check_cells
from sncosim.runner.spec import expand_cells, load_matrix
from sncosim.scenario import load_scenes
from tests.toml_text import scenario_text

ROOT = Path(__file__).resolve().parent.parent
NET = ROOT / "networks" / "intersection" / "intersection.net.xml"
ROU = ROOT / "networks" / "intersection" / "intersection.rou.xml"
GOOD = {"name": "t", "network": str(NET), "route_files": [str(ROU)], "seeds": [1], "warmup_s": 2.0,
        "duration_s": 1.0}
EGO = {"route": ["W_in", "E_out"]}
FAST = settings(max_examples=40, deadline=2000, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                      HealthCheck.too_slow])


TEXT = st.text(st.characters(blacklist_categories=("Cs",)), max_size=12)
SCALAR = st.one_of(st.booleans(), st.integers(-(2**70), 2**70), st.floats(allow_nan=True, allow_infinity=True),
                   TEXT, st.sampled_from(["", "\0", "a\nb", "..", "../x", "nope.xml", str(NET), str(ROU)]))
VALUE = st.recursive(SCALAR, lambda inner: st.one_of(st.lists(inner, max_size=3),
                                                     st.dictionaries(TEXT, inner, max_size=2)), max_leaves=6)
SCENARIO_KEYS = sorted(config.ScenarioFile.model_fields) + ["colour", ""]
MATRIX_KEYS = sorted(config.MatrixFile.model_fields) + ["colour"]


def _one_line_or_ok(path: Path, load) -> object:
    try:
        return load(path)
    except ConfigError as e:
        msg = str(e)
        assert "\n" not in msg and msg.startswith(f"{path}: "), msg
        return None


@FAST
@given(changes=st.dictionaries(st.sampled_from(SCENARIO_KEYS), VALUE, min_size=1, max_size=3),
       egos=st.lists(st.dictionaries(st.sampled_from(["route", "via_junction", "x"]), VALUE, max_size=2),
                     max_size=2) | st.just([EGO]))
def test_generated_scenario_files_are_accepted_or_one_line(tmp_path_factory, changes, egos):
    folder = tmp_path_factory.mktemp("s")
    path = folder / "s.toml"
    path.write_text(scenario_text({**GOOD, **changes}, egos))
    scenes = _one_line_or_ok(path, load_scenes)
    if scenes is not None:  # accepted: every number is finite and in range
        for s in scenes:
            assert all(math.isfinite(v) for v in (s.warmup_s, s.duration_s, s.step_s, s.begin_s))
            assert config.MIN_STEP_S <= s.step_s <= s.duration_s <= config.MAX_DURATION_S
            assert 0 <= s.seed <= config.MAX_SEED and s.warmup_s <= config.MAX_WARMUP_S


@FAST
@given(changes=st.dictionaries(st.sampled_from(MATRIX_KEYS), VALUE, min_size=1, max_size=3))
def test_generated_matrix_files_are_accepted_or_one_line(tmp_path_factory, changes):
    folder = tmp_path_factory.mktemp("m")
    (folder / "s.toml").write_text(scenario_text(GOOD, [EGO]))
    path = folder / "m.toml"
    path.write_text(scenario_text({"name": "m", "scenarios": ["s.toml"], "planners": ["idm"], **changes}, []))

    def load(p: Path):
        spec = load_matrix(p)
        cells = expand_cells(spec)
        check_cells(spec, cells)
        return cells

    cells = _one_line_or_ok(path, load)
    assert cells is None or len(cells) >= 1


@settings(max_examples=60, deadline=1000)
@given(data=st.binary(max_size=300) | st.text(max_size=200).map(str.encode)
       | st.integers(1, 4000).map(lambda n: ("a = " + "[" * n + "]" * n).encode()))
def test_any_bytes_are_a_dict_or_one_line(tmp_path_factory, data):
    path = tmp_path_factory.mktemp("b") / "x.toml"
    path.write_bytes(data)
    out = _one_line_or_ok(path, read_toml)
    assert out is None or isinstance(out, dict)


@settings(max_examples=80, deadline=None)
@given(text=st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr), st.integers().map(str), TEXT,
                      st.sampled_from(["nan", "inf", "-inf", "1e999", "0", "-0", "1e-400"])))
def test_number_options_are_finite_and_in_range_or_refused(text):
    for parse, low, high in ((config.positive_seconds, 0.0, config.MAX_TIME_S),
                             (config.positive_int, 1, config.MAX_CLI_INT),
                             (config.non_negative_int, 0, config.MAX_CLI_INT)):
        try:
            value = parse(text)
        except argparse.ArgumentTypeError as e:
            assert "\n" not in str(e)
            continue
        assert math.isfinite(value) and low <= value <= high


@pytest.mark.parametrize("changes", [{"seeds": [7], "step_s": 0.2}, {"begin_s": 10.0, "warmup_s": 0.0}])
def test_accepted_generated_scenarios_run(tmp_path, changes):
    from sncosim.runner.cell import run_cell

    path = tmp_path / "s.toml"
    path.write_text(scenario_text({**GOOD, **changes}, [EGO]))
    scene = load_scenes(path)[0]
    row = run_cell(scene, "idm", tmp_path / "out")
    assert row["status"] == "ok", row["error"]
