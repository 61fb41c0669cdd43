"""The one strict loader for the project's TOML files: scenario files and matrix files.

Each kind of file is a pydantic model here (``ScenarioFile``, ``MatrixFile``): an unknown key, a
wrong type (no coercion: ``"5"`` is not a number, ``true`` is not an int), a non-finite number or a
value out of its range is an error. Every error is one line, ``FILE: key: problem``, raised as
ConfigError (the CLI prints it and exits with code 2). Files named in a file are checked relative
to its folder. The domain code (``sncosim.scenario``, ``sncosim.runner.spec``) turns a validated
model into its frozen dataclasses; this module imports nothing else of sncosim.
"""

from __future__ import annotations

import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, TypeVar

import tomllib
from pydantic import AfterValidator, BaseModel, ConfigDict, Field, ValidationError, ValidationInfo, model_validator
from pydantic_core import PydanticCustomError

MIN_STEP_S, MAX_STEP_S = 0.01, 1.0  # s, the simulation step (SUMO counts time in ms)
MAX_TIME_S = 7 * 24 * 3600.0  # s, a bound on begin, warm-up, duration and timeout (a week of simulated time)
MAX_SEED = 2**31 - 1  # SUMO's --seed is a signed 32-bit int (measured: sumo refuses --seed 2147483648)
DEFAULT_MODEL_PLANNERS = ("ml",)  # base planners that take a checkpoint in a matrix


class ConfigError(ValueError):
    """A user's file is wrong; the message is one line naming the file and the key."""


def one_line(text: str) -> str:
    """``text`` with line breaks and other control characters escaped (for a one-line message)."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


def fail(source: object, key: str, problem: str) -> ConfigError:
    """The ConfigError ``SOURCE: KEY: PROBLEM`` (one line)."""
    return ConfigError(one_line(f"{source}: {key}: {problem}"))


def read_toml(path: Path) -> dict:
    """A TOML file as a dict: ConfigError naming the file when it is missing, unreadable, not
    UTF-8, malformed or nested too deeply."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(one_line(f"{path}: file not found"))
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
    if not value or not value.isprintable() or any(c in value for c in "/\\") or ".." in value:
        raise _problem("must be a non-empty printable name without '/', '\\' or '..'")
    return value


def _existing_file(value: str, info: ValidationInfo) -> str:
    if not (_base(info) / value).is_file():
        raise _problem(f"file not found: {value}")
    return value


def _checkpoint(value: str, info: ValidationInfo) -> str:
    if value and not (_base(info) / value).is_file():
        raise _problem(f"checkpoint not found: {value}")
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
Text = Annotated[str, Field(min_length=1)]
File = Annotated[str, AfterValidator(_existing_file)]
Checkpoint = Annotated[str, AfterValidator(_checkpoint)]
Seed = Annotated[int, Field(ge=0, le=MAX_SEED)]
Seconds = Annotated[float, Field(ge=0.0, le=MAX_TIME_S)]  # s, may be 0
PositiveSeconds = Annotated[float, Field(gt=0.0, le=MAX_TIME_S)]  # s
StepSeconds = Annotated[float, Field(ge=MIN_STEP_S, le=MAX_STEP_S)]  # s
Seeds = Annotated[list[Seed], Field(min_length=1), _unique("a seed")]


class StrictModel(BaseModel):
    """Base of every file model: unknown keys and coercions are errors, numbers are finite."""

    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False, frozen=True, protected_namespaces=())


# ------------------------------------------------------------------ scenario files


class EgoEntry(StrictModel):
    """One ``[[ego]]`` table: an explicit edge route, or a route drawn through a junction."""

    route: Annotated[list[Text], Field(min_length=1)] | None = None
    via_junction: Text | None = None

    @model_validator(mode="after")
    def _exactly_one(self) -> EgoEntry:
        if (self.route is None) == (self.via_junction is None):
            raise _problem("give exactly one of 'route' or 'via_junction'")
        return self


class ScenarioFile(StrictModel):
    """A scenario file (paths relative to the file's folder; times in s)."""

    name: Name
    description: str = ""
    network: File
    additional_files: list[File] = []
    route_files: list[File] = []
    seeds: Seeds = [1]
    warmup_s: Seconds = 60.0
    duration_s: PositiveSeconds = 25.0
    step_s: StepSeconds = 0.1
    begin_s: Seconds = 0.0
    ego: Annotated[list[EgoEntry], Field(min_length=1)]
    tags: list[Text] = []


# ------------------------------------------------------------------ matrix files


class MatrixFile(StrictModel):
    """A matrix file (paths relative to the file's folder; times in s)."""

    name: Name
    description: str = ""
    scenarios: Annotated[list[File], Field(min_length=1)]
    planners: Annotated[list[Text], Field(min_length=1), _unique("a planner")]
    models: Annotated[list[Checkpoint], _unique("a checkpoint")] = [""]  # "" = the planner's default
    model_planners: list[Text] = list(DEFAULT_MODEL_PLANNERS)
    seeds: Seeds | None = None
    scenes: Annotated[list[Annotated[int, Field(ge=0)]], Field(min_length=1)] | None = None
    duration_s: PositiveSeconds | None = None
    warmup_s: Seconds | None = None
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
        loc = tuple(err["loc"])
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
