"""The command line that reruns one cell of a results folder."""

from __future__ import annotations

import pandas as pd


def reproduce_command(row, manifest: dict, out_hint: str = "out/rerun") -> str:
    """`sncosim run <scenario> --planner P --scene K` when the scene is one of the scenario file's
    own (run_scene >= 0, or no run_scene column), else the matrix (or demo) restricted to the cell."""
    m = manifest.get("matrix", {})
    run_scene = row.get("run_scene", None)
    run_scene = int(row["scene"]) if run_scene is None or pd.isna(run_scene) else int(run_scene)
    if run_scene < 0:
        if m.get("file") and m.get("file") != "demo":
            return f"sncosim matrix {m['file']} --cell {row['cell']} --out {out_hint}"
        seeds = m.get("as_written", {}).get("seeds")
        seeds = f" --seeds {' '.join(map(str, seeds))}" if seeds else ""
        return f"sncosim demo{seeds} --cell {row['cell']} --out {out_hint}"
    files = m.get("scenario_files", {})
    scenario_file = files.get(row["scenario"], f"scenarios/{row['scenario']}.toml")
    model = f" --model {row['model']}" if row.get("model") else ""
    return f"sncosim run {scenario_file} --planner {row['planner']}{model} --scene {run_scene} --out {out_hint}"
