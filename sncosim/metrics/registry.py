"""A small name -> event-function registry (after waymax's metric registry), so the runner and
the report iterate one list.

The paper's five events are registered at import time under EVENT_NAMES; extra events (e.g. a
project-specific red-light metric) can be added with :func:`register_event` and then show up in
:func:`registered_names` and :func:`evaluate`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

from sncosim.metrics.events import EVENT_FUNCTIONS, EVENT_NAMES, EventResult
from sncosim.types import EpisodeLog

EventFn = Callable[[EpisodeLog], EventResult]

_REGISTRY: dict[str, EventFn] = dict(EVENT_FUNCTIONS)


def register_event(name: str, fn: EventFn, *, overwrite: bool = False) -> None:
    """Register ``fn`` under ``name``; refuses to replace an existing name unless ``overwrite``."""
    if name in _REGISTRY and not overwrite:
        raise KeyError(f"event {name!r} is already registered")
    _REGISTRY[name] = fn


def unregister_event(name: str) -> None:
    """Remove an extra registration; the paper's five events cannot be removed."""
    if name in EVENT_NAMES:
        raise KeyError(f"cannot unregister the paper's event {name!r}")
    _REGISTRY.pop(name, None)


def get_event(name: str) -> EventFn:
    """The event function registered under ``name`` (KeyError listing the known names)."""
    try:
        return _REGISTRY[name]
    except KeyError:
        raise KeyError(f"unknown event {name!r}; known: {', '.join(_REGISTRY)}") from None


def registered_names() -> tuple[str, ...]:
    """The paper's EVENT_NAMES first, then extra registrations in registration order."""
    extra = tuple(n for n in _REGISTRY if n not in EVENT_NAMES)
    return EVENT_NAMES + extra


def evaluate(log: EpisodeLog, names: Iterable[str] | None = None) -> dict[str, EventResult]:
    """Run the named events (default: all registered) on ``log``."""
    names = registered_names() if names is None else tuple(names)
    return {name: get_event(name)(log) for name in names}
