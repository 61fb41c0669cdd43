"""Atomic file writes: a temporary file beside the target, then a rename.

A reader (another worker, a resumed run, the report) sees the old file or the new one, never a
half-written one; a crash leaves at most a stray ``*.tmp<pid>`` file, never a torn target.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path


def atomic_write(path: str | os.PathLike, write: Callable[[Path], object], tmp_suffix: str = "") -> Path:
    """Create ``path`` (and its folder) by calling ``write(tmp)`` on a temporary file beside it and
    renaming that over ``path``. ``tmp_suffix`` ends the temporary name, for writers that insist
    on an extension (``np.savez`` appends ``.npz`` otherwise). Returns ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{path.name}.tmp{os.getpid()}{tmp_suffix}")
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """``text`` into ``path`` (UTF-8), atomically."""
    return atomic_write(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


def atomic_write_parquet(df, path: str | os.PathLike) -> Path:
    """A pandas DataFrame into ``path`` as Parquet (no index), atomically."""
    return atomic_write(path, lambda tmp: df.to_parquet(tmp, index=False))


def relative_to_cwd(path: str | os.PathLike) -> str:
    """``path`` relative to the working directory where possible (as written into manifests)."""
    try:
        return os.path.relpath(path)
    except ValueError:  # another drive on Windows
        return str(path)
