"""The one strict config loader: every problem is one line `FILE: key: problem`, never a traceback."""

from __future__ import annotations

from pathlib import Path

import pytest

from sncosim.config import MAX_SEED, ConfigError, MatrixFile, ScenarioFile, load_toml, read_toml, validate

ROOT = Path(__file__).resolve().parent.parent
NET = ROOT / "networks" / "intersection" / "intersection.net.xml"
GOOD = f'name = "t"\nnetwork = "{NET}"\n[[ego]]\nroute = ["W_in", "E_out"]\n'


def write(tmp_path: Path, text: str | bytes, name: str = "s.toml") -> Path:
    p = tmp_path / name
    p.write_bytes(text if isinstance(text, bytes) else text.encode())
    return p


def error_of(path: Path, model=ScenarioFile) -> str:
    with pytest.raises(ConfigError) as e:
        load_toml(model, path)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith(f"{path}: "), msg
    return msg[len(f"{path}: "):]


def test_defaults_of_a_minimal_scenario(tmp_path):
    f = load_toml(ScenarioFile, write(tmp_path, GOOD))
    assert (f.seeds, f.warmup_s, f.duration_s, f.step_s, f.begin_s) == ([1], 60.0, 25.0, 0.1, 0.0)
    assert isinstance(f.warmup_s, float) and f.ego[0].route == ["W_in", "E_out"] and f.ego[0].via_junction is None


@pytest.mark.parametrize(
    "extra, problem",
    [
        ("step_s = 0.001\n", "step_s: must be >= 0.01, got 0.001"),
        ("step_s = 2.0\n", "step_s: must be <= 1, got 2"),
        ("duration_s = 0\n", "duration_s: must be > 0, got 0"),
        ("duration_s = inf\n", "duration_s: must be a finite number, got inf"),
        ("warmup_s = nan\n", "warmup_s: must be a finite number, got nan"),
        ("warmup_s = -1.0\n", "warmup_s: must be >= 0, got -1"),
        ("begin_s = 1e300\n", "begin_s: must be <= 604800, got 1e+300"),
        ("warmup_s = true\n", "warmup_s: expected number, got bool"),
        ("seeds = [1, 1]\n", "seeds: lists a seed twice"),
        ("seeds = []\n", "seeds: must not be empty"),
        ("seeds = [-1]\n", "seeds[0]: must be >= 0, got -1"),
        (f"seeds = [{MAX_SEED + 1}]\n", f"seeds[0]: must be <= {MAX_SEED}, got {MAX_SEED + 1}"),
        ("seeds = [true]\n", "seeds[0]: expected int, got bool"),
        ("tags = [1]\n", "tags[0]: expected str, got int"),
        ("route_files = [\"nope.rou.xml\"]\n", "route_files[0]: file not found: nope.rou.xml"),
        ('"odd\\nkey" = 1\n', "odd\\nkey: unknown key (allowed: "),
        ("seeds = 3\n", "seeds: expected list, got int"),
    ],
)
def test_scenario_problems(tmp_path, extra, problem):
    # extra keys go before the [[ego]] table
    assert error_of(write(tmp_path, extra + GOOD)).startswith(problem)


@pytest.mark.parametrize(
    "name",
    ["", "a/b", "a\\\\b", "..", "x..y", "tab\\there"],
)
def test_names_are_safe_path_parts(tmp_path, name):
    assert error_of(write(tmp_path, GOOD.replace('name = "t"', f'name = "{name}"'))).startswith("name: must be")


def test_ego_tables(tmp_path):
    base = f'name = "t"\nnetwork = "{NET}"\n'
    assert error_of(write(tmp_path, base)) == "ego: missing required key"
    assert error_of(write(tmp_path, base + "ego = []\n")) == "ego: must not be empty"
    assert error_of(write(tmp_path, base + "ego = [1]\n")) == "ego[0]: expected a table, got int"
    assert error_of(write(tmp_path, base + "[[ego]]\nroute = []\n")) == "ego[0].route: must not be empty"
    assert error_of(write(tmp_path, base + "[[ego]]\nroute = ['a']\ncolour = 1\n")) == (
        "ego[0].colour: unknown key (allowed: adversaries, label, route, via_junction, warmup_s)")
    assert error_of(write(tmp_path, base + "[[ego]]\n")) == "ego[0]: give exactly one of 'route' or 'via_junction'"


def test_unknown_keys_are_reported_first(tmp_path):
    assert error_of(write(tmp_path, 'bogus = 1\nname = 3\n')).startswith("bogus: unknown key")


def test_unreadable_files_give_one_line(tmp_path):
    assert error_of(tmp_path / "none.toml") == "file not found"
    assert error_of(write(tmp_path, b'name = "\xff\xfe"\n')) == "not UTF-8 text (byte 8)"
    deep = "a = " + "[" * 5000 + "]" * 5000 + "\n"
    assert error_of(write(tmp_path, deep)).startswith("malformed TOML: ")
    assert error_of(write(tmp_path, 'name = "t\n')).startswith("malformed TOML: ")
    nested_ok = "tags = " + "[" * 50 + "]" * 50 + "\n" + GOOD  # parses, then is the wrong type
    assert error_of(write(tmp_path, nested_ok)) == "tags[0]: expected str, got list"


def test_matrix_models(tmp_path):
    write(tmp_path, GOOD)
    raw = {"name": "m", "scenarios": ["s.toml"], "planners": ["idm"]}
    m = validate(MatrixFile, raw, "m", tmp_path)
    assert (m.models, m.model_planners, m.seeds, m.scenes, m.timeout_s) == ([""], ["ml"], None, None, None)
    for bad, problem in [
        ({"planners": ["idm", "idm"]}, "planners: lists a planner twice"),
        ({"planners": []}, "planners: must not be empty"),
        ({"models": ["a.pt"]}, "models[0]: checkpoint not found: a.pt"),
        ({"scenes": [-1]}, "scenes[0]: must be >= 0, got -1"),
        ({"timeout_s": 0.0}, "timeout_s: must be > 0, got 0"),
        ({"duration_s": "5"}, "duration_s: expected number, got str"),
        ({"scenarios": ["s.toml", {"x": 1}]}, "scenarios[1]: expected str, got table"),
    ]:
        with pytest.raises(ConfigError) as e:
            validate(MatrixFile, {**raw, **bad}, "m", tmp_path)
        assert str(e.value) == f"m: {problem}"


def test_shipped_files_load():
    for p in sorted((ROOT / "scenarios").rglob("*.toml")):
        model = MatrixFile if p.name.endswith(".matrix.toml") else ScenarioFile
        load_toml(model, p)
        assert read_toml(p)
