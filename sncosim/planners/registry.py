"""The one registry of planners: name → factory. '<base>+fallback' wraps any non-expert base."""

from __future__ import annotations

from collections.abc import Callable

from sncosim.fallback import FallbackConfig
from sncosim.planners.base import Planner
from sncosim.planners.fallback import FALLBACK_SUFFIX, FallbackPlanner, split_fallback_name


class UnknownPlannerError(ValueError):
    """The user named a planner that does not exist."""


def _expert(model: str | None) -> Planner:
    from sncosim.planners.expert import ExpertPlanner

    return ExpertPlanner()


def _idm(model: str | None) -> Planner:
    from sncosim.planners.idm import IDMPlanner

    return IDMPlanner()


def _idm_red_runner(model: str | None) -> Planner:
    from sncosim.planners.idm import IDMParams, IDMPlanner

    return IDMPlanner(IDMParams(obey_signals=False), name="idm-redlight")


def _ml(model: str | None) -> Planner:
    from sncosim.planners.ml import MLPlanner

    return MLPlanner(model)


PLANNERS: dict[str, Callable[[str | None], Planner]] = {
    "expert": _expert,
    "idm": _idm,
    "idm-redlight": _idm_red_runner,
    "ml": _ml,
}


def planner_names() -> list[str]:
    names = list(PLANNERS)
    return names + [n + FALLBACK_SUFFIX for n in names if n != "expert"]


def is_planner_name(name: str) -> bool:
    """Whether ``name`` is a planner: a known one, or '<base>+fallback[no-family,...]' (an ablation)."""
    try:
        base, wrapped, _ = split_fallback_name(name)
    except ValueError:
        return False
    return base in PLANNERS and not (base == "expert" and wrapped)


def make_planner(name: str, model: str | None = None) -> Planner:
    """Build a planner by name (raises UnknownPlannerError with the list of known names)."""
    if not is_planner_name(name):
        raise UnknownPlannerError(f"unknown planner '{name}' (known: {', '.join(planner_names())}; "
                                  f"ablations: '<base>{FALLBACK_SUFFIX}[no-legality,no-stopping]')")
    base, wrapped, off = split_fallback_name(name)
    planner = PLANNERS[base](model)
    if wrapped:
        planner = FallbackPlanner(planner, FallbackConfig(off=off))
    return planner
