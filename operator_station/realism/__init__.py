"""How human-like a set of repeated demonstrations is: the realism statistics of operator motion datasets and
of real recorded human motion, computed by one documented method (:mod:`.statistics`), with loaders for real
recordings that ship with registry packages (:mod:`.real_data`) and the comparison (:mod:`.compare`).
"""

from __future__ import annotations

from operator_station.realism.statistics import Demo, RealismConfig, demo_set_statistics

__all__ = ["Demo", "RealismConfig", "demo_set_statistics"]
