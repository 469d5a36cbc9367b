"""A recorded trajectory cut to its motion (onset to end) when the generator recorded the boundaries (training
and the experiments use it; where the experiments' datasets come from is :mod:`lab.experiments.datasets`)."""

from __future__ import annotations

import numpy as np

from shared.trajectory import Trajectory

__all__ = ["motion_segment"]


def motion_segment(tr: Trajectory) -> Trajectory:
    """The part of ``tr`` between ``meta["motion_start_s"]`` and ``meta["motion_end_s"]`` (rest before and after
    removed), with times shifted so the onset is at 0 s; ``tr`` unchanged (times shifted) when the meta has no
    boundaries. The offline experiments know the boundaries; online, the station detects the onset."""
    a = tr.meta.get("motion_start_s")
    b = tr.meta.get("motion_end_s")
    t, v = tr.t_s, tr.values
    if a is not None and b is not None:
        sel = (t >= float(a) - 1e-9) & (t <= float(b) + 1e-9)
        if np.count_nonzero(sel) >= 2:
            t, v = t[sel], v[sel]
    return Trajectory(t - t[0], v, tr.channels, tr.task, tr.name, dict(tr.meta))
