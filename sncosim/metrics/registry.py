"""The metric registry: event name -> event function (after waymax's ``metrics/metric_factory.py``).

It is the one way an episode is scored: the runner calls :func:`score_events` (through
:func:`sncosim.metrics.score.score_episode`), and the result columns of the events are named
after :data:`EVENT_NAMES` / :func:`registered_names`. The paper's five events are registered
here, and the collision split (COLLISION_KIND_NAMES) after them; extra events (e.g. a
project-specific red-light metric) are added with :func:`register_event` and are then scored and
stored with them.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

from sncosim.metrics import events
from sncosim.metrics.events import EventResult
from sncosim.types import EpisodeLog

EventFn = Callable[[EpisodeLog], EventResult]

# The paper's five events (section IV-B "Metrics"), in the paper's order: the results columns.
EVENT_NAMES = ("collision", "close_call", "discomfort_braking", "passiveness", "off_route")
# The collision split (docs/results.md): what the ego touched, and whether it was at fault
# (nuPlan's rule). ``collision`` is their union (agent | static | kerb), the paper's row.
COLLISION_KIND_NAMES = ("collision_agent", "collision_static", "collision_kerb", "collision_at_fault")
BUILTIN_NAMES = EVENT_NAMES + COLLISION_KIND_NAMES

_REGISTRY: dict[str, EventFn] = {
    "collision": events.collision,
    "close_call": events.close_call,
    "discomfort_braking": events.discomfort_braking,
    "passiveness": events.passiveness,
    "off_route": events.off_route,
    "collision_agent": events.collision_agent,
    "collision_static": events.collision_static,
    "collision_kerb": events.collision_kerb,
    "collision_at_fault": events.collision_at_fault,
}


def register_event(name: str, fn: EventFn, *, overwrite: bool = False) -> None:
    """Register ``fn`` under ``name``; refuses to replace an existing name unless ``overwrite``."""
    if name in _REGISTRY and not overwrite:
        raise KeyError(f"event {name!r} is already registered")
    _REGISTRY[name] = fn


def unregister_event(name: str) -> None:
    """Remove an extra registration; the built-in events (BUILTIN_NAMES) cannot be removed."""
    if name in BUILTIN_NAMES:
        raise KeyError(f"cannot unregister the built-in event {name!r}")
    _REGISTRY.pop(name, None)


def get_event(name: str) -> EventFn:
    """The event function registered under ``name`` (KeyError listing the known names)."""
    try:
        return _REGISTRY[name]
    except KeyError:
        raise KeyError(f"unknown event {name!r}; known: {', '.join(_REGISTRY)}") from None


def registered_names() -> tuple[str, ...]:
    """The paper's EVENT_NAMES first, then the collision split, then extra registrations in
    registration order."""
    extra = tuple(n for n in _REGISTRY if n not in BUILTIN_NAMES)
    return BUILTIN_NAMES + extra


def score_events(log: EpisodeLog, names: Iterable[str] | None = None) -> dict[str, EventResult]:
    """Each named event (default: all registered, in :func:`registered_names` order) on ``log``."""
    names = registered_names() if names is None else tuple(names)
    return {name: get_event(name)(log) for name in names}
