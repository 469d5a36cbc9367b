"""Operator input sources: the human operator model, dataset presets, replay and pacing.

One interface for every source (:class:`InputSource`); the synthetic operator generates human-space motions
for the paper's tasks (:func:`generate_motion`), the presets build datasets like the paper's Table I
(:func:`generate_dataset`), and :class:`ReplaySource` plays them back in real time.

Names are imported lazily (PEP 562), so that :mod:`operator_station.retargeting` can use
:mod:`operator_station.human_body` without importing the operator model, which itself retargets.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "InputSource": "base",
    "INPUT_SOURCES": "base",
    "make_source": "base",
    "register_source": "base",
    "ReplaySource": "replay",
    "Segment": "replay",
    "Session": "replay",
    "build_session": "replay",
}

__all__ = list(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'operator_station.inputs' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"operator_station.inputs.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
