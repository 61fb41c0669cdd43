"""Small inline-SVG charts for the report (no JS, no external files)."""

from __future__ import annotations

import html
import math
from collections.abc import Callable, Sequence

PALETTE = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf")


def _num(v) -> str:
    """A float as its exact repr (for data-* attributes)."""
    return repr(float(v))


def _e(s) -> str:
    return html.escape(str(s), quote=True)


def hbar(items: Sequence[tuple[str, float]], value_fmt: Callable[[float], str] = lambda v: f"{v:.2f}",
         counts: Sequence[int] | None = None, width: int = 460, bar_h: int = 18) -> str:
    """Horizontal bars, one per (label, value >= 0), scaled to the largest value."""
    if not items:
        return ""
    label_w = 170
    vmax = max(v for _, v in items) or 1.0
    h = bar_h * len(items) + 8
    out = [f"<svg class='chart' xmlns='http://www.w3.org/2000/svg' width='{width}' height='{h}' "
           f"viewBox='0 0 {width} {h}'>"]
    for i, (label, v) in enumerate(items):
        y = 4 + i * bar_h
        w = (width - label_w - 110) * v / vmax
        extra = f" ({counts[i]})" if counts is not None else ""
        out.append(
            f"<g data-label='{_e(label)}' data-value='{_num(v)}'><text x='{label_w - 6}' y='{y + bar_h * 0.7:.1f}' "
            f"text-anchor='end' font-size='12'>{_e(label)}</text><rect x='{label_w}' y='{y + 2}' width='{w:.1f}' "
            f"height='{bar_h - 4}' fill='{PALETTE[i % len(PALETTE)]}'/><text x='{label_w + w + 4:.1f}' "
            f"y='{y + bar_h * 0.7:.1f}' font-size='12'>{_e(value_fmt(v))}{extra}</text></g>"
        )
    out.append("</svg>")
    return "".join(out)


def lines(series: Sequence[tuple[str, Sequence[tuple[float, float]], bool]], xlabel: str = "",
          xticks: Sequence[tuple[float, str]] = (), width: int = 380, height: int = 230) -> str:
    """Line chart: series of (name, [(x, y)], dashed). Dashed = without fallback, as in Fig. 3."""
    pts = [p for _, s, _ in series for p in s if not math.isnan(p[1])]
    if not pts:
        return "<p class='muted'>no data</p>"
    left, right, top, bottom = 48, 10, 10, 50 + 12 * ((len(series) + 1) // 2)
    height = max(height, 160 + bottom)
    xs = [p[0] for p in pts] + [t[0] for t in xticks]
    x0, x1 = min(xs), max(xs)
    x1 = x1 if x1 > x0 else x0 + 1
    y1 = max(p[1] for p in pts) * 1.1 or 1.0
    pw, ph = width - left - right, height - top - bottom

    def X(x):
        return left + pw * (x - x0) / (x1 - x0)

    def Y(y):
        return top + ph * (1 - y / y1)

    out = [f"<svg class='chart' xmlns='http://www.w3.org/2000/svg' width='{width}' height='{height}' "
           f"viewBox='0 0 {width} {height}'>",
           f"<line x1='{left}' y1='{top + ph}' x2='{left + pw}' y2='{top + ph}' stroke='#444'/>",
           f"<line x1='{left}' y1='{top}' x2='{left}' y2='{top + ph}' stroke='#444'/>"]
    for k in range(5):
        y = y1 * k / 4
        out.append(f"<text x='{left - 4}' y='{Y(y) + 4:.1f}' text-anchor='end' font-size='10'>{y:.3g}</text>"
                   f"<line x1='{left}' x2='{left + pw}' y1='{Y(y):.1f}' y2='{Y(y):.1f}' stroke='#eee'/>")
    for x, lab in xticks:
        out.append(f"<text x='{X(x):.1f}' y='{top + ph + 14}' text-anchor='middle' font-size='10'>{_e(lab)}</text>")
    if xlabel:
        out.append(f"<text x='{left + pw / 2}' y='{top + ph + 28}' text-anchor='middle' font-size='11'>"
                   f"{_e(xlabel)}</text>")
    for i, (name, s, dashed) in enumerate(series):
        color = PALETTE[(i // 2) % len(PALETTE)] if len(series) > 1 else PALETTE[0]
        color = color if dashed else PALETTE[(i // 2 + 1) % len(PALETTE)]
        d = " ".join(f"{X(x):.1f},{Y(y):.1f}" for x, y in s if not math.isnan(y))
        dash = " stroke-dasharray='5,4'" if dashed else ""
        out.append(f"<polyline data-series='{_e(name)}' points='{d}' fill='none' stroke='{color}' stroke-width='2'"
                   f"{dash}/>")
        out += [f"<circle cx='{X(x):.1f}' cy='{Y(y):.1f}' r='3' fill='{color}'><title>{_e(name)}: {y:.1f}</title>"
                f"</circle>" for x, y in s if not math.isnan(y)]
        ly = top + ph + 40 + 12 * (i // 2)
        lx = left + (pw / 2) * (i % 2)
        out.append(f"<line x1='{lx}' x2='{lx + 18}' y1='{ly - 4}' y2='{ly - 4}' stroke='{color}' stroke-width='2'"
                   f"{dash}/><text x='{lx + 22}' y='{ly}' font-size='10'>{_e(name)}</text>")
    out.append("</svg>")
    return "".join(out)
