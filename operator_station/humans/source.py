"""The synthetic human operator as an input source (registered as ``synthetic``): trials of one task from the
operator model, retargeted to the robot and played in a loop with rests in between."""

from __future__ import annotations

import numpy as np

from operator_station.humans.operator_model import generate_motion, operator_config
from operator_station.humans.tasks import build_task
from operator_station.inputs.base import InputSource, register_source
from operator_station.inputs.replay import ReplaySource, build_session
from operator_station.retargeting import Retargeting, RetargetingConfig

__all__ = ["synthetic_source"]


@register_source("synthetic")
def synthetic_source(*, task: str = "BottleTable", seed: int = 0, n_motions: int = 4, rest_s: float = 5.0,
                     loop: bool = True, generator: str = "2.0.0") -> InputSource:  # fmt: skip
    """``n_motions`` trials of ``task`` (seeded by ``seed``, operator model version ``generator``), with
    ``rest_s`` [s] of rest between them."""
    cfg = operator_config(generator)
    rt = Retargeting(RetargetingConfig(human=cfg.body))
    rng = np.random.default_rng(seed)
    motions = []
    for i in range(n_motions):
        plan = build_task(task, rng)
        human = generate_motion(plan, rng, speed_factor=1.0, config=cfg, retargeting=rt, name=f"{task}_{i}")
        motions.append(rt.retarget(human))
    return ReplaySource(build_session(motions, rest_s=rest_s), loop=loop)
