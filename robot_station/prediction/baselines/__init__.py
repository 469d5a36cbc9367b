"""Baseline forecasters on the same data and interface as the ProMP predictor: hold-last-sample (what delayed
teleoperation shows), constant velocity, and the paper's LSTM (PyTorch, imported lazily)."""

from robot_station.prediction.baselines.base import Forecaster
from robot_station.prediction.baselines.constant_velocity import ConstantVelocity
from robot_station.prediction.baselines.hold_last import HoldLast

__all__ = ["Forecaster", "HoldLast", "ConstantVelocity", "LstmForecaster"]


def __getattr__(name: str):
    if name == "LstmForecaster":
        from robot_station.prediction.baselines.lstm import LstmForecaster

        return LstmForecaster
    raise AttributeError(name)
