"""Operator input sources: the human operator model, dataset presets, replay and pacing.

One interface for every source (:class:`InputSource`); the synthetic operator generates human-space motions
for the paper's tasks (:func:`generate_motion`), the presets build datasets like the paper's Table I
(:func:`generate_dataset`), and :class:`ReplaySource` plays them back in real time.
"""

from operator_station.inputs.base import INPUT_SOURCES, InputSource, make_source, register_source
from operator_station.inputs.human_body import HumanBody
from operator_station.inputs.operator_model import OperatorConfig, generate_motion
from operator_station.inputs.pacer import Pacer, PacerStats
from operator_station.inputs.presets import GENERATOR_VERSION, PRESETS, TABLE_I, generate_dataset
from operator_station.inputs.replay import ReplaySource, Segment, Session, build_session
from operator_station.inputs.tasks import MULTIPLE_TASKS, TASKS, TaskOptions, build_task

__all__ = [
    "InputSource",
    "INPUT_SOURCES",
    "make_source",
    "register_source",
    "HumanBody",
    "OperatorConfig",
    "generate_motion",
    "Pacer",
    "PacerStats",
    "GENERATOR_VERSION",
    "PRESETS",
    "TABLE_I",
    "generate_dataset",
    "ReplaySource",
    "Segment",
    "Session",
    "build_session",
    "MULTIPLE_TASKS",
    "TASKS",
    "TaskOptions",
    "build_task",
]
