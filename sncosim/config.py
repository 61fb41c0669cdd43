"""The one strict loader for the project's TOML files: scenario files and matrix files.

Each kind of file is a pydantic model here (``ScenarioFile``, ``MatrixFile``): an unknown key, a
wrong type (no coercion: ``"5"`` is not a number, ``true`` is not an int), a non-finite number or a
value out of its range is an error. Every error is one line, ``FILE: key: problem``, raised as
ConfigError (the CLI prints it and exits with code 2). Files named in a file are checked relative
to its folder. The domain code (``sncosim.scenario``, ``sncosim.runner.spec``) turns a validated
model into its frozen dataclasses; this module imports nothing else of sncosim.
"""

from __future__ import annotations

import functools
import typing
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, TypeVar

import tomllib
from pydantic import AfterValidator, BaseModel, ConfigDict, Field, ValidationError, ValidationInfo, model_validator
from pydantic_core import PydanticCustomError

MIN_STEP_S, MAX_STEP_S = 0.01, 1.0  # s, the simulation step (SUMO counts time in ms)
MAX_TIME_S = 7 * 24 * 3600.0  # s, a bound on begin_s and timeout_s (a week)
# s, warm-up and closed-loop bounds: an hour of simulated time is 36,000 SUMO steps at 0.1 s
# (a few minutes of wall clock on the shipped networks); the shipped scenarios use at most 300 s.
# These keep a typo (warmup_s = 1e12) from running for days; runner.episode enforces the same.
MAX_WARMUP_S = 3600.0
MAX_DURATION_S = 3600.0
MAX_SEED = 2**31 - 1  # SUMO's --seed is a signed 32-bit int (measured: sumo refuses --seed 2147483648)
ROUTE_END_MARGIN_M = 3.0  # m: an episode is complete once the ego's front bumper is this close to its route's end
MAX_NAME_CHARS = 100  # a name becomes part of file names (most file systems allow 255 bytes)
MAX_TEXT_CHARS = 200  # planner names, tags, routes ids: one printable line
MAX_LIST_ITEMS = 10_000  # seeds, scenes, ego entries, files: far above any real matrix
DEFAULT_MODEL_PLANNERS = ("ml",)  # base planners that take a checkpoint in a matrix
# root elements SUMO accepts (measured on the shipped files: networks <net>, route files <routes>,
# additional files <additional>, <add> or <routes>)
XML_ROOTS = {"network": ("net",), "route file": ("routes",), "additional file": ("additional", "add", "routes")}


class ConfigError(ValueError):
    """A user's file is wrong; the message is one line naming the file and the key."""


def one_line(text: str) -> str:
    """``text`` with line breaks and other control characters escaped (for a one-line message)."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


def fail(source: object, key: str, problem: str) -> ConfigError:
    """The ConfigError ``SOURCE: KEY: PROBLEM`` (one line)."""
    return ConfigError(one_line(f"{source}: {key}: {problem}"))


def file_problem(path: Path) -> str:
    """Why ``path`` is not a readable regular file ('' when it is): missing, a folder, a
    symlink loop, a name too long, unreadable. Never raises."""
    try:
        resolved = Path(path).resolve(strict=True)
    except RuntimeError:  # Python < 3.13: a symlink loop
        return "symlink loop"
    except FileNotFoundError:
        return "file not found"
    except OSError as e:
        return f"cannot use the path: {e.strerror or type(e).__name__}"
    try:
        if not resolved.is_file():
            return "not a regular file"
        with open(resolved, "rb"):
            pass
    except OSError as e:
        return f"cannot read: {e.strerror or type(e).__name__}"
    return ""


def read_toml(path: Path) -> dict:
    """A TOML file as a dict: ConfigError naming the file when it is missing, unreadable, not
    UTF-8, malformed or nested too deeply."""
    path = Path(path)
    problem = file_problem(path)
    if problem:
        raise ConfigError(one_line(f"{path}: {problem}"))
    try:
        data = path.read_bytes()
    except OSError as e:
        raise ConfigError(one_line(f"{path}: cannot read: {e.strerror or e}")) from None
    try:
        return tomllib.loads(data.decode("utf-8"))
    except UnicodeDecodeError as e:
        raise ConfigError(one_line(f"{path}: not UTF-8 text (byte {e.start})")) from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(one_line(f"{path}: malformed TOML: {e}")) from None
    except RecursionError:
        raise ConfigError(one_line(f"{path}: malformed TOML: arrays or tables nested too deeply")) from None


# ------------------------------------------------------------------ value types


def _problem(message: str) -> PydanticCustomError:
    return PydanticCustomError("sncosim_config", message)


def _name(value: str) -> str:
    if (not value or not value.isprintable() or any(c in value for c in "/\\") or ".." in value or value.startswith(".")
            or value != value.strip() or len(value) > MAX_NAME_CHARS):
        raise _problem(f"must be a printable name of 1 to {MAX_NAME_CHARS} characters, not starting with '.', "
                       "without '/', '\\', '..' or surrounding blanks")
    return value


def _text(value: str) -> str:
    if not value or not value.isprintable() or len(value) > MAX_TEXT_CHARS:
        raise _problem(f"must be one printable line of 1 to {MAX_TEXT_CHARS} characters")
    return value


def _path_problem(value: str, info: ValidationInfo) -> str:
    if not value or "\0" in value:
        return "must be a non-empty path"
    problem = file_problem(_base(info) / value)
    return f"{problem}: {value}" if problem else ""


def _xml_file(kind: str):
    """A validator: the file exists and is well-formed XML with one of XML_ROOTS[kind] as its root."""
    def check(value: str, info: ValidationInfo) -> str:
        problem = _path_problem(value, info)
        if not problem:
            problem = xml_problem(_base(info) / value, kind)
        if problem:
            raise _problem(problem)
        return value

    return AfterValidator(check)


def xml_problem(path: Path, kind: str) -> str:
    """Why ``path`` is not a SUMO ``kind`` file ('' when it parses with the right root element)."""
    resolved = Path(path).resolve()
    st = resolved.stat()
    return _xml_problem(str(resolved), st.st_mtime_ns, st.st_size, kind)


@functools.lru_cache(maxsize=64)
def _xml_problem(path: str, mtime_ns: int, size: int, kind: str) -> str:
    """(cached per file version) the XML check of xml_problem."""
    roots = XML_ROOTS[kind]
    name = Path(path).name
    try:
        root = None
        for _, el in ET.iterparse(path, events=("start",)):
            if root is None:
                root = el.tag
                if root not in roots:
                    return f"{name} is not a SUMO {kind} (root element <{root}>, expected <{'> or <'.join(roots)}>)"
            el.clear()
        if root is None:
            return f"{name} is not a SUMO {kind} (empty)"
    except ET.ParseError as e:
        return f"{name} is not a SUMO {kind} (not well-formed XML: {e})"
    except (OSError, ValueError, UnicodeError) as e:
        return f"{name} is not a SUMO {kind} ({type(e).__name__}: {e})"
    return ""


def _checkpoint(value: str, info: ValidationInfo) -> str:
    if value:
        problem = _path_problem(value, info)
        if problem:
            raise _problem(f"checkpoint {problem}".replace("checkpoint file not found", "checkpoint not found"))
    return value


def _plain_file(value: str, info: ValidationInfo) -> str:
    problem = _path_problem(value, info)
    if problem:
        raise _problem(problem)
    return value


def _base(info: ValidationInfo) -> Path:
    """The folder relative paths resolve against (validation context ``base``)."""
    return Path((info.context or {})["base"])


def _unique(what: str):
    def check(values: list) -> list:
        if len(set(values)) != len(values):
            raise _problem(f"lists {what} twice")
        return values

    return AfterValidator(check)


Name = Annotated[str, AfterValidator(_name)]
Text = Annotated[str, AfterValidator(_text)]
Description = Annotated[str, Field(max_length=10_000)]
NetworkFile = Annotated[str, _xml_file("network")]
RouteFile = Annotated[str, _xml_file("route file")]
AdditionalFile = Annotated[str, _xml_file("additional file")]
File = Annotated[str, AfterValidator(_plain_file)]
Checkpoint = Annotated[str, AfterValidator(_checkpoint)]
Seed = Annotated[int, Field(ge=0, le=MAX_SEED)]
Seconds = Annotated[float, Field(ge=0.0, le=MAX_TIME_S)]  # s, may be 0
WarmupSeconds = Annotated[float, Field(ge=0.0, le=MAX_WARMUP_S)]  # s, may be 0
DurationSeconds = Annotated[float, Field(gt=0.0, le=MAX_DURATION_S)]  # s
PositiveSeconds = Annotated[float, Field(gt=0.0, le=MAX_TIME_S)]  # s
StepSeconds = Annotated[float, Field(ge=MIN_STEP_S, le=MAX_STEP_S)]  # s
SceneIndex = Annotated[int, Field(ge=0, le=MAX_LIST_ITEMS)]
Seeds = Annotated[list[Seed], Field(min_length=1, max_length=MAX_LIST_ITEMS), _unique("a seed")]


class StrictModel(BaseModel):
    """Base of every file model: unknown keys and coercions are errors, numbers are finite."""

    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False, frozen=True, protected_namespaces=())


# ------------------------------------------------------------------ scenario files


# The adversary kinds a scenario may name (issue #13). The runtime behaviours live in
# sncosim/sumo/adversaries.py; a test checks that both lists agree.
ADVERSARY_KINDS = (
    "red_light_runner",  # a cross-street vehicle enters on red as the ego's signal turns green
    "yellow_dilemma_leader",  # the ego's leader brakes hard at yellow (or goes late)
    "left_turn_no_yield",  # an oncoming left-turner takes the ego's right of way
    "gap_taker",  # an impatient minor-road / right-turn-on-red driver takes a short gap
    "jaywalker",  # a pedestrian crosses against the signal or late
    "sudden_brake_leader",  # the ego's leader brakes beyond SUMO's normal deceleration
    "cut_in",  # a neighbour-lane vehicle cuts into a short gap before the stop line
    "turning_truck",  # a bus or truck turns across the ego's path
    "blocked_lane",  # a stopped vehicle blocks the ego's lane just past the junction
    "inattentive_follower",  # followers with SUMO's driverstate device behind the ego
)


def _adversary_kind(value: str) -> str:
    if value not in ADVERSARY_KINDS:
        raise _problem(f"unknown adversary kind {value!r} (known: {', '.join(ADVERSARY_KINDS)})")
    return value


Intensity = Annotated[float, Field(ge=0.0, le=1.0)]  # 0 = harmless, 1 = the worst setting of the kind


class AdversaryEntry(StrictModel):
    """One adversary of an ``[[ego]]`` entry: a named misbehaviour of background traffic near the
    ego's next signalized junction, with an intensity knob."""

    kind: Annotated[Text, AfterValidator(_adversary_kind)]
    intensity: Intensity = 0.5
    # s: the ego's time to arrival at the conflict point that triggers a time-synchronised kind
    # (None = the kind's default)
    trigger_tta_s: Annotated[float, Field(ge=0.0, le=60.0)] | None = None
    junction: Text | None = None  # the junction it acts at (None = the ego's next signalized one)
    params: Annotated[dict[Text, float], Field(max_length=32)] = {}  # kind-specific overrides


class EgoEntry(StrictModel):
    """One ``[[ego]]`` table: an explicit edge route, or a route drawn through a junction; optionally
    its own warm-up (to time the ego's arrival against the signal program), a label and adversaries."""

    route: Annotated[list[Text], Field(min_length=1, max_length=MAX_LIST_ITEMS)] | None = None
    via_junction: Text | None = None
    warmup_s: WarmupSeconds | None = None  # s, overrides the scenario's warmup_s for this entry
    label: Text = ""  # free text shown in reports, e.g. "J1 left, late green"
    adversaries: Annotated[list[AdversaryEntry], Field(max_length=16)] = []

    @model_validator(mode="after")
    def _exactly_one(self) -> EgoEntry:
        if (self.route is None) == (self.via_junction is None):
            raise _problem("give exactly one of 'route' or 'via_junction'")
        return self


class ScenarioFile(StrictModel):
    """A scenario file (paths relative to the file's folder; times in s)."""

    name: Name
    description: Description = ""
    network: NetworkFile
    additional_files: Annotated[list[AdditionalFile], Field(max_length=MAX_LIST_ITEMS)] = []
    route_files: Annotated[list[RouteFile], Field(max_length=MAX_LIST_ITEMS)] = []
    seeds: Seeds = [1]
    warmup_s: WarmupSeconds = 60.0
    duration_s: DurationSeconds = 25.0
    step_s: StepSeconds = 0.1
    begin_s: Seconds = 0.0
    ego: Annotated[list[EgoEntry], Field(min_length=1, max_length=MAX_LIST_ITEMS)]
    tags: Annotated[list[Text], Field(max_length=MAX_LIST_ITEMS)] = []

    @model_validator(mode="after")
    def _at_least_one_step(self) -> ScenarioFile:
        if self.duration_s < self.step_s:
            raise PydanticCustomError("sncosim_config", "must be >= step_s ({step}), got {duration}",
                                      {"key": "duration_s", "step": f"{self.step_s:g}",
                                       "duration": f"{self.duration_s:g}"})
        return self


# ------------------------------------------------------------------ matrix files


class MatrixFile(StrictModel):
    """A matrix file (paths relative to the file's folder; times in s)."""

    name: Name
    description: Description = ""
    scenarios: Annotated[list[File], Field(min_length=1, max_length=MAX_LIST_ITEMS)]
    planners: Annotated[list[Text], Field(min_length=1, max_length=MAX_LIST_ITEMS), _unique("a planner")]
    # "" = the planner's default checkpoint
    models: Annotated[list[Checkpoint], Field(max_length=MAX_LIST_ITEMS), _unique("a checkpoint")] = [""]
    model_planners: Annotated[list[Text], Field(max_length=MAX_LIST_ITEMS)] = list(DEFAULT_MODEL_PLANNERS)
    seeds: Seeds | None = None
    scenes: Annotated[list[SceneIndex], Field(min_length=1, max_length=MAX_LIST_ITEMS),
                      _unique("a scene")] | None = None
    duration_s: DurationSeconds | None = None
    warmup_s: WarmupSeconds | None = None
    timeout_s: PositiveSeconds | None = None


# ------------------------------------------------------------------ loading

M = TypeVar("M", bound=StrictModel)


def validate(model: type[M], raw: Mapping, source: object, base: Path) -> M:
    """``raw`` validated as ``model`` (``source`` names it in errors; files resolve against ``base``).

    Raises ConfigError with the first problem, unknown keys first.
    """
    try:
        return model.model_validate(raw, context={"base": Path(base)})
    except ValidationError as e:
        errors = sorted(e.errors(), key=lambda err: err["type"] != "extra_forbidden")
        err = errors[0]
        loc = tuple(err["loc"]) or ((err.get("ctx") or {}).get("key", ""),)
        raise fail(source, _key(loc) or "(file)", _describe(err, model, loc)) from None


def load_toml(model: type[M], path: str | Path) -> M:
    """Read ``path`` and validate it as ``model`` (files named in it resolve against its folder)."""
    path = Path(path)
    return validate(model, read_toml(path), path, path.parent)


def _key(loc: tuple) -> str:
    """('ego', 0, 'route') -> 'ego[0].route'."""
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


_EXPECTED = {"int_type": "int", "float_type": "number", "string_type": "str", "list_type": "list",
             "bool_type": "bool", "model_type": "a table", "dict_type": "a table"}
_BOUNDS = {"greater_than": (">", "gt"), "greater_than_equal": (">=", "ge"), "less_than": ("<", "lt"),
           "less_than_equal": ("<=", "le")}


def _describe(err: dict, model: type[StrictModel], loc: tuple) -> str:
    kind, value = err["type"], err.get("input")
    if kind == "extra_forbidden":
        sub = _model_at(model, loc[:-1])
        allowed = f" (allowed: {', '.join(sorted(sub.model_fields))})" if sub else ""
        return f"unknown key{allowed}"
    if kind == "missing":
        return "missing required key"
    if kind in _EXPECTED:
        return f"expected {_EXPECTED[kind]}, got {_type_name(value)}"
    if kind == "finite_number":
        return f"must be a finite number, got {value}"
    if kind in _BOUNDS:
        op, bound = _BOUNDS[kind]
        return f"must be {op} {_number(err['ctx'][bound])}, got {_number(value)}"
    if kind == "too_short":
        return "must not be empty"
    return err["msg"]


def _number(value: object) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def _type_name(value: object) -> str:
    return "table" if isinstance(value, dict) else type(value).__name__


def _model_at(model: type[StrictModel], loc: tuple) -> type[StrictModel] | None:
    """The model that validates the table at ``loc`` (None when there is none)."""
    for part in loc:
        if isinstance(part, int):
            continue
        field = model.model_fields.get(part)
        found = _model_in(field.annotation) if field else None
        if found is None:
            return None
        model = found
    return model


def _model_in(annotation) -> type[StrictModel] | None:
    if isinstance(annotation, type) and issubclass(annotation, StrictModel):
        return annotation
    for arg in typing.get_args(annotation):
        found = _model_in(arg)
        if found is not None:
            return found
    return None


# ------------------------------------------------------------------ command-line numbers (argparse types)

MAX_CLI_INT = 2**31 - 1  # a bound on every integer option (seeds, counts)


def cli_number(cast, low: float, low_ok: bool, high: float):
    """An argparse ``type``: ``cast`` of the text, finite and in [low, high] (or (low, high])."""
    import argparse
    import math

    def parse(text: str):
        try:
            value = cast(text)
        except (TypeError, ValueError):
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
        if value < low or (value == low and not low_ok) or value > high:
            raise argparse.ArgumentTypeError(f"must be {'>=' if low_ok else '>'} {low:g} and <= {high:g}, got {text}")
        return value

    parse.__name__ = cast.__name__  # argparse names the type in its message
    return parse


positive_int = cli_number(int, 1, True, MAX_CLI_INT)
non_negative_int = cli_number(int, 0, True, MAX_CLI_INT)
seed_int = cli_number(int, 0, True, MAX_SEED)
positive_seconds = cli_number(float, 0.0, False, MAX_TIME_S)  # s
non_negative_seconds = cli_number(float, 0.0, True, MAX_TIME_S)  # s
positive_float = cli_number(float, 0.0, False, 1e9)
non_negative_float = cli_number(float, 0.0, True, 1e9)
