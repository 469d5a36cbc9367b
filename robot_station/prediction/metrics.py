"""Error measures of the prediction experiments (METHOD.md, "Metrics")."""

from __future__ import annotations

from typing import Sequence

import numpy as np

from shared.channels import LEFT_HAND, RIGHT_HAND

__all__ = ["hand_rms_cm", "posture_rms_deg", "joint_channels"]


def _idx(channels: Sequence[str], names: Sequence[str]) -> np.ndarray:
    return np.array([list(channels).index(n) for n in names])


def hand_rms_cm(pred: np.ndarray, truth: np.ndarray, channels: Sequence[str]) -> float:
    """RMS over time of the Euclidean hand position error, averaged over the two hands [cm].

    Args:
        pred, truth: (n, C) in the order of ``channels`` (which must hold both hands' x, y, z) [m].
    """
    out = []
    for hand in (LEFT_HAND, RIGHT_HAND):
        i = _idx(channels, hand)
        out.append(np.sqrt(np.mean(np.sum((pred[:, i] - truth[:, i]) ** 2, axis=1))))
    return float(100.0 * np.mean(out))


def joint_channels(channels: Sequence[str]) -> list[str]:
    """The joint (posture) channels among ``channels``: those of :mod:`shared.channels` with kind "joint"."""
    from shared.channels import COMMAND_CHANNELS

    kinds = {c.name: c.kind for c in COMMAND_CHANNELS}
    return [c for c in channels if kinds.get(c) == "joint"]


def posture_rms_deg(pred: np.ndarray, truth: np.ndarray, channels: Sequence[str]) -> float:
    """RMS over time and over the joint channels of the posture error [deg]."""
    i = _idx(channels, joint_channels(channels))
    return float(np.degrees(np.sqrt(np.mean((pred[:, i] - truth[:, i]) ** 2))))
