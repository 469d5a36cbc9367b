"""The one interface of everything that produces operator commands: replayed recordings now, devices later.

A source is polled by the operator station's loop at its own rate with the operator's clock time ``t_ns``
(:meth:`InputSource.sample`). It returns the newest command (robot space, the 20 channels of
:data:`shared.channels.CHANNEL_NAMES` in that order) or ``None`` when it has nothing (not started, ended,
device not ready). Sources are chosen by name from :data:`INPUT_SOURCES`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, Callable

import numpy as np

from shared.channels import CHANNEL_NAMES
from shared.errors import ConfigError

__all__ = ["InputSource", "INPUT_SOURCES", "register_source", "make_source"]


class InputSource(ABC):
    """Produces operator commands in robot space.

    Attributes:
        channels: names of the values returned by :meth:`sample` (always
            :data:`shared.channels.CHANNEL_NAMES`).
    """

    channels: tuple[str, ...] = CHANNEL_NAMES

    def start(self, t0_ns: int) -> None:
        """Begin at operator time ``t0_ns`` [ns] (the source's time origin). Default: nothing to do."""

    @abstractmethod
    def sample(self, t_ns: int) -> np.ndarray | None:
        """The command at operator time ``t_ns`` [ns]: shape (20,) in CHANNEL_NAMES order (m, rad), read-only,
        or ``None`` if there is none (before start, after the end, device not ready)."""

    @property
    @abstractmethod
    def finished(self) -> bool:
        """True once the source will never produce another command."""

    def close(self) -> None:
        """Release resources (devices, files). Default: nothing to do."""

    def __enter__(self) -> "InputSource":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


#: source name -> factory(**options) -> InputSource
INPUT_SOURCES: dict[str, Callable[..., InputSource]] = {}


def register_source(name: str) -> Callable[[Callable[..., InputSource]], Callable[..., InputSource]]:
    """Decorator registering a source factory under ``name``."""

    def deco(factory: Callable[..., InputSource]) -> Callable[..., InputSource]:
        if name in INPUT_SOURCES:
            raise ConfigError(f"input source {name!r} is already registered")
        INPUT_SOURCES[name] = factory
        return factory

    return deco


def make_source(name: str, **options: Any) -> InputSource:
    """Build the source registered as ``name`` with ``options``."""
    if name not in INPUT_SOURCES:
        raise ConfigError(f"unknown input source {name!r}; valid: {', '.join(sorted(INPUT_SOURCES)) or '(none)'}")
    return INPUT_SOURCES[name](**options)
