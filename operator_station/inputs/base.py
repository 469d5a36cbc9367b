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

__all__ = ["InputSource", "INPUT_SOURCES", "SOURCE_ARGS", "register_source", "make_source", "make_source_from_spec"]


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
#: source name -> how the ARGS of ``--input NAME:ARGS`` become the factory's options (absent: it takes none)
SOURCE_ARGS: dict[str, Callable[[str], dict[str, Any]]] = {}


def register_source(
    name: str, *, args: Callable[[str], dict[str, Any]] | None = None
) -> Callable[[Callable[..., InputSource]], Callable[..., InputSource]]:
    """Decorator registering a source factory under ``name``; ``args`` parses the ARGS of ``NAME:ARGS`` into
    the factory's options (raising :class:`shared.errors.ConfigError` that names the expected form)."""

    def deco(factory: Callable[..., InputSource]) -> Callable[..., InputSource]:
        if name in INPUT_SOURCES:
            raise ConfigError(f"input source {name!r} is already registered")
        INPUT_SOURCES[name] = factory
        if args is not None:
            SOURCE_ARGS[name] = args
        return factory

    return deco


def make_source_from_spec(spec: str, **options: Any) -> InputSource:
    """Build the source a ``KIND[:ARGS]`` spec names (``teleop operator --input``): ARGS parsed by the kind's own
    rule, and of ``options`` (every source option the command line has) those its factory takes."""
    import inspect

    name, _, arg = spec.partition(":")
    if name not in INPUT_SOURCES:
        raise ConfigError(f"unknown input source {name!r}; valid: {', '.join(sorted(INPUT_SOURCES)) or '(none)'}")
    if arg and name not in SOURCE_ARGS:
        raise ConfigError(f"--input {name} takes no arguments, got {spec!r}")
    kw = SOURCE_ARGS[name](arg) if name in SOURCE_ARGS else {}
    accepted = inspect.signature(INPUT_SOURCES[name]).parameters
    kw.update({k: v for k, v in options.items() if k in accepted and k not in kw})
    return INPUT_SOURCES[name](**kw)


def make_source(name: str, **options: Any) -> InputSource:
    """Build the source registered as ``name`` with ``options``."""
    if name not in INPUT_SOURCES:
        raise ConfigError(f"unknown input source {name!r}; valid: {', '.join(sorted(INPUT_SOURCES)) or '(none)'}")
    return INPUT_SOURCES[name](**options)
