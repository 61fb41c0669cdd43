"""A git revision's ``sncosim`` package, exported for the benches that run it beside the working tree."""

from __future__ import annotations

import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def export_sncosim(rev: str, folder: Path) -> Path:
    """Write revision ``rev``'s ``sncosim`` package into ``folder``/baseline (``git archive``) and return
    that folder: the PYTHONPATH under which a worker process imports the revision's code."""
    out = Path(folder) / "baseline"
    out.mkdir()
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "sncosim"], check=True,
                             capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(out)], input=archive, check=True)
    return out
