"""Trace and plans files of a cell: compact Parquet, read back as plain float64 frames.

Format 2 (docs/results.md, "Trace" and "Storage"): one Parquet file per cell and kind, one row
group, zstd, no Parquet statistics and no pandas/Arrow schema blobs (they were ~11 kB per file):

- every real-valued column but ``time`` is float32; positions (``x, y, rear_x, rear_y,
  stop_x0 .. stop_y1`` of a trace, ``x, y`` of plans) are float32 offsets from a per-file origin
  (whole metres near the ego's path), stored in the file's key-value metadata under ``sncosim``
  as JSON ``{"format": 2, "origin": [x0, y0]}``. An offset below 512 m in float32 is within
  2**-16 m = 15 µm of its float64 value (measured on the demo matrix: see docs/results.md);
- ``time`` (s) is float64 and kept only on ego rows (an agent row's time is its step's);
- rows are sorted by (kind, id, step), so each object's track is contiguous: with Parquet's
  BYTE_STREAM_SPLIT encoding of the floats, zstd finds the slowly varying high bytes;
- strings (``id, kind, decision, ...``) and the per-object constants ``length, width`` are
  dictionary-encoded; ``step`` and ``k`` delta-encoded int32.

:func:`read_trace` / :func:`read_plans` undo all of it: float64 columns, absolute positions,
``time`` on every row, rows in (step, kind, id) order (a plans frame: (step, which, k)).
A file without the ``sncosim`` metadata (format 1: float64, absolute) is read as it is.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from sncosim.files import atomic_write

FORMAT = 2
META_KEY = b"sncosim"
X_COLUMNS = ("x", "rear_x", "stop_x0", "stop_x1")  # stored relative to origin[0]
Y_COLUMNS = ("y", "rear_y", "stop_y0", "stop_y1")  # stored relative to origin[1]
FLOAT64_COLUMNS = ("time",)  # exact: event times and the reference alignment (round(t, 3)) read them
DICTIONARY_NUMERIC = ("length", "width")  # constant per object: a dictionary of a few values
INT_COLUMNS = ("step", "k")  # int32, DELTA_BINARY_PACKED
# zstd level: 3 is zstd's own default; level 9 saved 1 % on the demo matrix's traces at twice the time
ZSTD_LEVEL = 3


def _origin(df: pd.DataFrame) -> tuple[float, float]:
    """Whole metres at the middle of the ego's path (of all rows when there is no ego row)."""
    rows = df[df["kind"] == "ego"] if "kind" in df else df
    if not len(rows):
        rows = df
    xs, ys = rows["x"].to_numpy(float), rows["y"].to_numpy(float)
    if not len(xs) or not np.isfinite(xs).any():
        return 0.0, 0.0
    return (float(np.round((np.nanmin(xs) + np.nanmax(xs)) / 2)), float(np.round((np.nanmin(ys) + np.nanmax(ys)) / 2)))


def encode(df: pd.DataFrame, sort_by: tuple[str, ...], origin: tuple[float, float] | None = None) -> pa.Table:
    """``df`` (a trace or plans frame, float64 absolute) as the Arrow table of format 2."""
    x0, y0 = origin if origin is not None else _origin(df)
    d = df.reset_index(drop=True)
    d = d.sort_values(list(sort_by), kind="stable") if len(d) else d
    is_agent = (d["kind"] != "ego").to_numpy() if "kind" in d else None
    arrays, names = [], []
    for col in d.columns:
        s = d[col]
        if col in INT_COLUMNS:
            arr = pa.array(s.to_numpy().astype(np.int32))
        elif s.dtype.kind == "f":
            v = s.to_numpy(np.float64)
            if col in FLOAT64_COLUMNS:
                arr = pa.array(np.where(is_agent, np.nan, v) if is_agent is not None else v, from_pandas=True)
            else:
                v = v - x0 if col in X_COLUMNS else v - y0 if col in Y_COLUMNS else v
                arr = pa.array(v.astype(np.float32), from_pandas=True)
        elif s.dtype.kind in "iu":
            arr = pa.array(s.to_numpy().astype(np.int64))
        else:
            try:  # str / object columns of strings and missing values (NaN, None -> null)
                arr = pa.array(s, from_pandas=True).cast(pa.string())
            except (pa.ArrowInvalid, pa.ArrowTypeError, pa.ArrowNotImplementedError):  # mixed objects: as text
                arr = pa.array(s.astype(object).where(s.notna(), None).map(lambda x: x if x is None else str(x)),
                               type=pa.string(), from_pandas=True)
        arrays.append(arr)
        names.append(col)
    meta = {META_KEY: json.dumps({"format": FORMAT, "origin": [x0, y0]}).encode()}
    return pa.Table.from_arrays(arrays, names=names).replace_schema_metadata(meta)


def write_table(table: pa.Table, path: str | os.PathLike) -> Path:
    """``table`` as one Parquet row group (encodings of the module doc), written atomically."""
    strings = [f.name for f in table.schema if pa.types.is_string(f.type)]
    dictionary = [*strings, *(c for c in DICTIONARY_NUMERIC if c in table.column_names)]
    split = [f.name for f in table.schema if pa.types.is_floating(f.type) and f.name not in dictionary]
    delta = {c: "DELTA_BINARY_PACKED" for c in INT_COLUMNS if c in table.column_names}
    meta = table.schema.metadata or {}

    def write(tmp: Path) -> None:
        # store_schema=False drops the schema's metadata: the origin goes in as key-value metadata
        with pq.ParquetWriter(tmp, table.schema.remove_metadata(), compression="zstd", compression_level=ZSTD_LEVEL,
                              use_dictionary=dictionary, column_encoding={**{c: "BYTE_STREAM_SPLIT" for c in split},
                                                                          **delta},
                              write_statistics=False, store_schema=False) as w:
            w.write_table(table.replace_schema_metadata(None), row_group_size=max(1, table.num_rows))
            w.add_key_value_metadata({k.decode(): v.decode() for k, v in meta.items()})

    return atomic_write(path, write)


def write_trace(df: pd.DataFrame, path: str | os.PathLike) -> Path:
    """A trace frame (sncosim.runner.cell.trace_frame) as a format-2 file."""
    return write_table(encode(df, ("kind", "id", "step")), path)


def write_plans(df: pd.DataFrame, path: str | os.PathLike, origin: tuple[float, float] | None = None) -> Path:
    """A plans frame (sncosim.runner.cell.plans_frame) as a format-2 file."""
    return write_table(encode(df, ("step", "which", "k"), origin), path)


def file_meta(path: str | os.PathLike) -> dict:
    """The ``sncosim`` metadata of a trace or plans file ({} for a format-1 file)."""
    meta = pq.read_schema(path).metadata or {}
    return json.loads(meta[META_KEY]) if META_KEY in meta else {}


def _decode(table: pa.Table) -> pd.DataFrame:
    meta = table.schema.metadata or {}
    info = json.loads(meta[META_KEY]) if META_KEY in meta else {}
    df = table.replace_schema_metadata(None).to_pandas()
    if not info:
        return df
    x0, y0 = info.get("origin", (0.0, 0.0))
    for col in df.columns:
        if df[col].dtype == np.float32:
            df[col] = df[col].astype(np.float64)
        elif col in INT_COLUMNS:
            df[col] = df[col].astype(np.int64)
    for col in X_COLUMNS:
        if col in df:
            df[col] += x0
    for col in Y_COLUMNS:
        if col in df:
            df[col] += y0
    return df


def read_trace(path: str | os.PathLike, columns: list[str] | None = None,
               order: str = "step, kind, id") -> pd.DataFrame:
    """A trace file as the frame trace_frame built: float64, absolute positions, ``time`` on
    every row, rows ordered by (step, kind, id); ``order="step"``: by step only (stable, cheaper:
    within a step, the file's (kind, id) order). ``columns``: only those (and what the order and
    the time fill need)."""
    need = None if columns is None else list(dict.fromkeys([*columns, "step", "kind", "id", *(
        ["time"] if "time" in columns else [])]))
    df = _decode(pq.ParquetFile(path).read(columns=need))
    if "time" in df and "kind" in df and df["time"].isna().any():
        ego = df["kind"] == "ego"
        by_step = pd.Series(df.loc[ego, "time"].to_numpy(), index=df.loc[ego, "step"].to_numpy())
        df["time"] = df["time"].fillna(df["step"].map(by_step))
    if order == "step":
        df = df.iloc[np.argsort(df["step"].to_numpy(), kind="stable")].reset_index(drop=True)
    else:
        df = df.sort_values(["step", "kind", "id"], kind="stable").reset_index(drop=True)
    return df if columns is None else df[[c for c in need if c in df]]


def read_plans(path: str | os.PathLike) -> pd.DataFrame:
    """A plans file as plans_frame built it (float64, absolute), in (step, which, k) order."""
    df = _decode(pq.ParquetFile(path).read())
    return df.sort_values(["step", "which", "k"], kind="stable").reset_index(drop=True)
