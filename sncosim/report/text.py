"""Table I as plain text (for the terminal after a matrix run)."""

from __future__ import annotations

import pandas as pd

from sncosim.metrics.registry import EVENT_NAMES
from sncosim.report.formatting import fmt, pct
from sncosim.report.tables import EVENT_TITLES, REFERENCE_PLANNER, pair_change_rates, planner_order, rate_of, table_one

COLUMN_WIDTH = 21  # characters per event column


def table_one_text(df: pd.DataFrame) -> str:
    """Table I as plain text (events per 1,000 miles, change rate of X+fallback vs X)."""
    rates, pairs = table_one(df)
    if rates.empty:
        return "Table I: no successful cells"
    w = COLUMN_WIDTH
    lines = ["Table I - events per 1,000 miles (count)",
             f"{'planner':<22}{'scenes':>7}{'miles':>8}" + "".join(f"{EVENT_TITLES[e]:>{w}}" for e in EVENT_NAMES)]
    for p in planner_order(rates["planner"].unique()):
        first = rate_of(rates, p, EVENT_NAMES[0])
        cells = "".join(f"{fmt(rate_of(rates, p, e)['rate']):>{w - 6}} ({int(rate_of(rates, p, e)['count']):>3})"
                        for e in EVENT_NAMES)
        label = p + (" (reference)" if p == REFERENCE_PLANNER else "")
        lines.append(f"{label:<22}{int(first['episodes']):>7}{first['miles']:>8.2f}" + cells)
        for base, with_fallback in pairs:
            if p == with_fallback:
                change = pair_change_rates(rates, base, with_fallback)
                lines.append(f"{'  change rate':<22}{'':>7}{'':>8}" + "".join(f"{pct(change[e]):>{w}}"
                                                                         for e in EVENT_NAMES))
    return "\n".join(lines)
