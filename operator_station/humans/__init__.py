"""The synthetic human operator: the operator model (:func:`generate_motion`), the paper's tasks
(:func:`build_task`) and the dataset presets like the paper's Table I (:func:`generate_dataset`).

It produces human-space motions that :mod:`operator_station.retargeting` maps to the robot; the operator
station plays them like any other input (:mod:`operator_station.humans.source` registers it as ``synthetic``),
and the lab's experiments use it to make datasets.
"""

from __future__ import annotations

from operator_station.humans.operator_model import OperatorConfig, generate_motion, operator_config
from operator_station.humans.presets import GENERATOR_VERSION, GENERATOR_VERSIONS, PRESETS, TABLE_I, generate_dataset
from operator_station.humans.tasks import MULTIPLE_TASKS, TASKS, TaskOptions, build_task

__all__ = ["OperatorConfig", "generate_motion", "GENERATOR_VERSION", "GENERATOR_VERSIONS", "operator_config", "PRESETS", "TABLE_I", "generate_dataset",
           "MULTIPLE_TASKS", "TASKS", "TaskOptions", "build_task"]  # fmt: skip
