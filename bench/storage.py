"""Storage of a results folder per ego-mile, and what the compact trace format costs in precision.

    PYTHONPATH=. python bench/storage.py DIR [--convert]

Prints MB (10^6 bytes, file sizes) and MB per ego-mile (miles: the sum of results.parquet's
``miles``) of each part of the folder: traces, plans, reference, cells, results.parquet, maps
and the report. ``--convert``: every trace and plans file is also rewritten in the current format
(sncosim.tracefile) into a temporary folder and read back; prints the sizes before and after and
the largest absolute difference per float column between the file as stored and the read-back
(for a folder written in format 1, float64: the error float32 introduces). Target (issue #14):
traces, plans and reference <= 0.5 MB per ego-mile.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

from sncosim import tracefile as T

PARTS = ("traces", "plans", "reference", "cells", "results.parquet", "maps", "report", "report.html")


def size(path: Path) -> tuple[int, int]:
    """Bytes and number of files under ``path`` (a file or a folder)."""
    if path.is_file():
        return path.stat().st_size, 1
    files = [p for p in path.rglob("*") if p.is_file()] if path.is_dir() else []
    return sum(p.stat().st_size for p in files), len(files)


def convert(root: Path) -> tuple[int, int, dict]:
    """Bytes of the stored trace and plans files, bytes once rewritten, max |error| per column."""
    before = after = 0
    err: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for kind, write, read, order in (("traces", T.write_trace, T.read_trace, ["step", "kind", "id"]),
                                         ("plans", T.write_plans, T.read_plans, ["step", "which", "k"])):
            for i, f in enumerate(sorted((root / kind).rglob("*.parquet"))):
                df = read(f)
                out = Path(tmp) / f"{kind}{i}.parquet"
                write(df, out)
                before += f.stat().st_size
                after += out.stat().st_size
                back = read(out)
                want = df.sort_values(order, kind="stable").reset_index(drop=True)
                for col in want.columns:
                    if want[col].dtype.kind == "f" and want[col].notna().any():
                        e = float(np.nanmax(np.abs(want[col].to_numpy() - back[col].to_numpy())))
                        key = f"{kind}.{col}"
                        err[key] = max(err.get(key, 0.0), e)
    return before, after, err


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("folder", type=Path)
    ap.add_argument("--convert", action="store_true", help="rewrite traces and plans in the current format")
    args = ap.parse_args()
    root = args.folder
    miles = float(pd.read_parquet(root / "results.parquet", columns=["miles"])["miles"].sum())
    print(f"{root}: {miles:.2f} ego-miles")
    print(f"{'part':<18}{'files':>7}{'MB':>9}{'MB / mi':>9}")
    kept = 0
    for part in PARTS:
        b, n = size(root / part)
        if part in ("traces", "plans", "reference"):
            kept += b
        print(f"{part:<18}{n:>7}{b / 1e6:>9.3f}{b / 1e6 / miles:>9.3f}")
    print(f"{'traces+plans+ref':<18}{'':>7}{kept / 1e6:>9.3f}{kept / 1e6 / miles:>9.3f}  (target <= 0.5 MB / mi)")
    if args.convert:
        before, after, err = convert(root)
        print(f"\ntraces + plans as stored {before / 1e6:.3f} MB ({before / 1e6 / miles:.3f} MB / mi), "
              f"rewritten {after / 1e6:.3f} MB ({after / 1e6 / miles:.3f} MB / mi)")
        print("max |stored - read back| per float column:")
        for k, v in sorted(err.items()):
            print(f"  {k:<24}{v:.2e}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
