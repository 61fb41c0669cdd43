"""Golden results: one scene per shipped scenario x every planner, digested so a refactor can be
checked to change nothing (results row minus wall-clock columns, trace and plans content hashes).

Refresh deliberately (when a change is *meant* to alter behaviour) with:
    .venv/bin/python -m tests.golden --refresh
"""

from __future__ import annotations

import hashlib
import json
import math
import sys
import tempfile
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parent.parent
GOLDEN_FILE = ROOT / "tests" / "data" / "golden.json"
SCENARIOS = ("intersection", "grid", "unsignalized", "arterial", "intersection_redlight", "bologna")
PLANNERS = ("expert", "idm", "idm-redlight", "ml", "idm+fallback", "idm-redlight+fallback", "ml+fallback")
WALL_COLUMNS = ("wall_s",)


def frame_digest(df: pd.DataFrame) -> str:
    """sha256 of a DataFrame's values and column names (order-sensitive, exact floats)."""
    h = hashlib.sha256(",".join(map(str, df.columns)).encode())
    h.update(pd.util.hash_pandas_object(df, index=False).to_numpy().tobytes())
    return h.hexdigest()


def _plain(v):
    if isinstance(v, float) and math.isnan(v):
        return "nan"
    if hasattr(v, "item"):
        return _plain(v.item())
    return v


def golden_cell(scenario: str, planner: str, out_dir: Path) -> dict:
    """Run scene 0 of ``scenario`` with ``planner``; return its digest record."""
    from sncosim.runner.cell import run_cell
    from sncosim.scenario import load_scenes

    scene = load_scenes(ROOT / "scenarios" / f"{scenario}.toml")[0]
    row = run_cell(scene, planner, out_dir)
    rec = {k: _plain(v) for k, v in sorted(row.items()) if k not in WALL_COLUMNS}
    from sncosim.tracefile import read_plans, read_trace

    for col, read in (("trace", read_trace), ("plans", read_plans)):
        rel = row.get(col)
        if isinstance(rel, str) and rel:
            rec[f"{col}_sha256"] = frame_digest(read(out_dir / rel))
    return rec


def compute_all() -> dict:
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for s in SCENARIOS:
            for p in PLANNERS:
                out[f"{s}/{p}"] = golden_cell(s, p, Path(tmp) / s)
    return out


if __name__ == "__main__":
    if "--refresh" not in sys.argv:
        sys.exit("usage: python -m tests.golden --refresh")
    GOLDEN_FILE.write_text(json.dumps(compute_all(), indent=1, sort_keys=True) + "\n")
    print(f"wrote {GOLDEN_FILE}")
