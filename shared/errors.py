"""One exception tree for the whole project.

Every error raised by Prescient code derives from :class:`PrescientError`, so a station loop can catch
exactly what is ours and let programming errors surface. Messages say what went wrong *and how to fix it*.
Third-party errors are wrapped with ``raise ... from e``.
"""

from __future__ import annotations

__all__ = [
    "PrescientError",
    "ConfigError",
    "DecodeError",
    "ValidationError",
    "TransportError",
    "ClockError",
    "DatasetError",
    "ModelError",
    "PredictionError",
    "ControllerError",
    "SimulationError",
    "RenderError",
    "MissingDependencyError",
]


class PrescientError(Exception):
    """Base of every error raised by Prescient."""


class ConfigError(PrescientError, ValueError):
    """A configuration value is invalid (the message names the field, the bad value and the valid range)."""


class DecodeError(PrescientError, ValueError):
    """A wire payload could not be decoded: malformed, unknown version, missing field, wrong type, NaN/inf or
    oversized. Stations count, log and drop such payloads and keep running."""

    def __init__(self, message: str, *, reason: str = "malformed") -> None:
        super().__init__(message)
        #: a short machine-readable reason, used as a counter key (e.g. "version", "nan", "oversized").
        self.reason = reason


class ValidationError(PrescientError, ValueError):
    """A well-formed value is outside what may be executed (out of range, wrong channel set, stale)."""

    def __init__(self, message: str, *, reason: str = "invalid") -> None:
        super().__init__(message)
        self.reason = reason


class TransportError(PrescientError):
    """Zenoh session or link problem (cannot open, cannot connect, authentication failure)."""


class ClockError(PrescientError):
    """Clock synchronisation is not available or not converged."""


class DatasetError(PrescientError):
    """A dataset file or directory is malformed (the message names the file and line)."""


class ModelError(PrescientError):
    """A trained model cannot be loaded or does not match what is asked of it."""


class PredictionError(PrescientError, ValueError):
    """Inputs to the predictor are invalid (NaN, wrong channel count, non-increasing times, ...)."""


class ControllerError(PrescientError):
    """The whole-body controller could not be built or solved."""


class SimulationError(PrescientError):
    """The MuJoCo scene could not be built or stepped."""


class RenderError(PrescientError):
    """Offscreen rendering is unavailable (the message says which Debian packages / MUJOCO_GL to use)."""


class MissingDependencyError(PrescientError, ImportError):
    """An optional dependency is not installed (the message gives the pip command)."""
