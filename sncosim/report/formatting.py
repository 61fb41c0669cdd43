"""Number formats shared by the text and HTML renderings ('–' for a missing value)."""

from __future__ import annotations

import math


def fmt(v: float | None, digits: int = 1) -> str:
    """``v`` with thousands separators and ``digits`` decimals."""
    return "–" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:,.{digits}f}"


def pct(v: float | None, digits: int = 1) -> str:
    """A ratio as a signed percentage (0.123 -> '+12.3%')."""
    return "–" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{100 * v:+.{digits}f}%"
