"""Number formats shared by the text and HTML renderings ('–' for a missing value)."""

from __future__ import annotations

import math


def fmt(v: float | None, digits: int = 1) -> str:
    """``v`` with thousands separators and ``digits`` decimals."""
    return "–" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:,.{digits}f}"


def pct(v: float | None, digits: int = 1) -> str:
    """A ratio as a signed percentage (0.123 -> '+12.3%')."""
    return "–" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{100 * v:+.{digits}f}%"


NOT_SIGNIFICANT = "ns"  # the text mark of a change not significant at 1 - rates.CONFIDENCE (5 %)


def pct_interval(lo: float | None, hi: float | None, digits: int = 0) -> str:
    """An interval of ratios as signed percentages ('[-96%, +129%]'; 'inf' for an open end)."""
    def one(v):
        if v is None or (isinstance(v, float) and math.isnan(v)):
            return "–"
        return "+inf" if math.isinf(v) else f"{100 * v:+.{digits}f}%"

    return f"[{one(lo)}, {one(hi)}]"


def pval(p: float | None) -> str:
    """A p-value: two significant digits, '<0.001' below 0.001, '–' when undefined."""
    if p is None or (isinstance(p, float) and math.isnan(p)):
        return "–"
    return "<0.001" if p < 0.001 else f"{p:.2g}" if p < 0.1 else f"{p:.2f}"
