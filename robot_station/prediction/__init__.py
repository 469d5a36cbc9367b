"""Prediction of the operator's motion: task ProMPs with recognition, time modulation and conditioning.

Offline API (experiments, outside evaluations)::

    lib = TaskLibrary.fit({"reach": [traj1, traj2, ...], "wave": [...]})     # any channels, any sampling
    out = PrompPredictor(lib).predict(t_s, values, t_query_s)                # values (n, C), times [s]
    out.recognition.task, out.recognition.confidence, out.recognition.alpha, out.mean  # (q, C)

Online API (the robot station, each 100 Hz tick): :class:`OnlinePredictor`.
"""

from robot_station.prediction.calibration import Calibration
from robot_station.prediction.config import OnlineConfig, PrompConfig
from robot_station.prediction.online import OnlinePredictor, Prediction
from robot_station.prediction.predictor import MotionPrediction, PrompPredictor
from robot_station.prediction.promp import TaskPromp
from robot_station.prediction.recognition import Recognition
from robot_station.prediction.task_library import TaskLibrary, group_by_task

__all__ = [
    "Calibration",
    "MotionPrediction",
    "OnlineConfig",
    "OnlinePredictor",
    "Prediction",
    "PrompConfig",
    "PrompPredictor",
    "Recognition",
    "TaskLibrary",
    "TaskPromp",
    "group_by_task",
]
