"""TOML text from Python values, including the values a strict loader must refuse (nan, inf,
wrong types, nested tables): what the reliability tests and bench/bad_inputs.py write."""

from __future__ import annotations

import json
import math


def toml_value(v) -> str:
    """One TOML value: strings JSON-quoted, floats with nan/inf spelled as TOML does."""
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {toml_value(x)}" for k, x in v.items()) + "}"
    return str(v)


def scenario_text(top: dict, egos: list[dict]) -> str:
    """A scenario file: the top-level keys, then one [[ego]] table per entry of ``egos``."""
    lines = [f"{json.dumps(k)} = {toml_value(v)}" for k, v in top.items()]
    for e in egos:
        lines += ["[[ego]]"] + [f"{json.dumps(k)} = {toml_value(v)}" for k, v in e.items()]
    return "\n".join(lines) + "\n"
