"""The synchronisation error the operator perceives (pure: no I/O, times passed in).

At each display event (a new frame shown, or during a freeze the moment the missing frame would have been
shown), ``sync_error_cm`` is the distance between the robot's *achieved* hand positions in the frame on screen
(``VideoFrame.state.l_hand`` / ``r_hand``, captured with the frame) and the operator's hand command at the
moment of display (the newest command sampled at or before the display time, operator clock). Both are in the
robot frame, so no clock conversion is involved. It includes the whole-body controller's tracking error; the
split into ``tracking_cm`` (achieved - executed reference, robot side) and ``reference_cm`` (executed reference
- operator command now: what prediction and delay leave) is reported alongside.

With perfect prescient compensation (Penco et al. 2023, eq. 4: the robot executes the command predicted for
``t + tau_f + tau_b_hat``, and the frame is shown ``tau_b_hat`` after capture) the frame on screen shows the
operator's present, and ``sync_error_cm`` goes to the tracking error alone.
"""

from __future__ import annotations

import bisect
from collections import deque
from dataclasses import dataclass
from typing import Literal

import numpy as np

from shared.sample_ring import SampleRing
from shared.channels import LEFT_HAND, RIGHT_HAND, channel_indices
from shared.errors import ConfigError, ValidationError
from shared.messages import RobotState

__all__ = ["SyncError", "sync_error", "CommandHistory", "SyncErrorTracker"]

_L_IDX = channel_indices(LEFT_HAND)
_R_IDX = channel_indices(RIGHT_HAND)


@dataclass(frozen=True)
class SyncError:
    """The sync error at one display event.

    Attributes:
        t_display_ns: operator clock of the display event [ns].
        camera: stream of the event.
        kind: "frame" or "freeze".
        left_cm, right_cm: |achieved hand in the shown frame - operator's hand command now| [cm].
        sync_error_cm: mean of the two hands [cm].
        tracking_cm: mean over hands of |achieved - executed reference| at capture [cm].
        reference_cm: mean over hands of |executed reference - operator's command now| [cm].
        scheduled: the frame was played out at a fixed latency (False in pass-through, before L is chosen).
    """

    t_display_ns: int
    camera: str
    kind: Literal["frame", "freeze"]
    left_cm: float
    right_cm: float
    sync_error_cm: float
    tracking_cm: float
    reference_cm: float
    scheduled: bool = True


def sync_error(
    state: RobotState,
    command_values: np.ndarray,
    *,
    t_display_ns: int,
    camera: str = "head",
    kind: Literal["frame", "freeze"] = "frame",
    scheduled: bool = True,
) -> SyncError:
    """Sync error between the state captured with the frame on screen and the operator's command now.

    Args:
        state: the robot state carried by the shown frame (hand positions [m], robot frame).
        command_values: shape (N_CHANNELS,), the operator's command at display time (channel order of
            :data:`shared.channels.CHANNEL_NAMES`, metres).
        t_display_ns: display time [ns, operator clock] (recorded only).
        camera, kind, scheduled: which event (recorded only).
    """
    v = np.asarray(command_values, dtype=np.float64).reshape(-1)
    if v.shape[0] <= max(_L_IDX.max(), _R_IDX.max()) or not np.all(np.isfinite(v)):
        raise ValidationError(f"command of shape {v.shape} is not a finite command vector", reason="shape")
    cmd_l, cmd_r = v[_L_IDX], v[_R_IDX]
    left = float(np.linalg.norm(np.asarray(state.l_hand) - cmd_l)) * 100.0
    right = float(np.linalg.norm(np.asarray(state.r_hand) - cmd_r)) * 100.0
    trk = 50.0 * float(
        np.linalg.norm(np.asarray(state.l_hand) - state.l_hand_ref) + np.linalg.norm(np.asarray(state.r_hand) - state.r_hand_ref)
    )
    ref = 50.0 * float(np.linalg.norm(np.asarray(state.l_hand_ref) - cmd_l) + np.linalg.norm(np.asarray(state.r_hand_ref) - cmd_r))
    return SyncError(int(t_display_ns), camera, kind, left, right, 0.5 * (left + right), trk, ref, scheduled)


class CommandHistory:
    """The operator's recent commands, to look up "the command at that moment" (bounded, pure).

    Args:
        maxlen: commands kept (at 100 Hz, 512 covers about 5 s).
    """

    def __init__(self, maxlen: int = 512) -> None:
        if maxlen < 1:
            raise ConfigError(f"maxlen={maxlen!r} must be >= 1")
        self._t: deque[int] = deque(maxlen=maxlen)
        self._v: deque[np.ndarray] = deque(maxlen=maxlen)

    def __len__(self) -> int:
        return len(self._t)

    def push(self, t_operator_ns: int, values: np.ndarray) -> None:
        """Add a command sampled at ``t_operator_ns`` [ns]; times must not decrease."""
        if self._t and t_operator_ns < self._t[-1]:
            raise ValidationError(
                f"command time {t_operator_ns} ns is before the previous one ({self._t[-1]} ns)", reason="stale"
            )
        a = np.array(values, dtype=np.float64).reshape(-1)
        a.setflags(write=False)
        self._t.append(int(t_operator_ns))
        self._v.append(a)

    def at(self, t_ns: int) -> np.ndarray | None:
        """Values of the newest command sampled at or before ``t_ns`` (None if there is none)."""
        i = bisect.bisect_right(self._t, int(t_ns)) - 1
        return None if i < 0 else self._v[i]


class SyncErrorTracker:
    """Collects :class:`SyncError` samples: the most recent ``maxlen`` per camera as numpy rings written at
    creation (a snapshot is a few memcpy, and memory does not grow while they fill), and the newest sample per
    camera as an object (not thread-safe; the owner locks)."""

    FIELDS: tuple[str, ...] = ("sync_error_cm", "left_cm", "right_cm", "tracking_cm", "reference_cm")

    def __init__(self, maxlen: int = 16_384) -> None:
        if maxlen < 1:
            raise ConfigError(f"maxlen={maxlen!r} must be >= 1")
        self._maxlen = int(maxlen)
        self._newest: SyncError | None = None
        self._latest: dict[str, SyncError] = {}
        self._rings: dict[str, dict[str, SampleRing]] = {}

    def add(self, e: SyncError) -> None:
        self._newest = e
        self._latest[e.camera] = e
        rings = self._rings.get(e.camera)
        if rings is None:
            rings = {f: SampleRing(self._maxlen) for f in self.FIELDS + ("freeze", "scheduled")}
            self._rings[e.camera] = rings
        for f in self.FIELDS:
            rings[f].append(getattr(e, f))
        rings["freeze"].append(1.0 if e.kind == "freeze" else 0.0)
        rings["scheduled"].append(1.0 if e.scheduled else 0.0)

    @property
    def latest(self) -> SyncError | None:
        return self._newest

    def latest_for(self, camera: str) -> SyncError | None:
        """The newest sample of ``camera`` (None if none)."""
        return self._latest.get(camera)

    def arrays(self, camera: str) -> dict[str, np.ndarray]:
        """Copies of one camera's samples: each field of :attr:`FIELDS` [cm] plus "freeze" and "scheduled"
        (1.0 / 0.0), all of shape (n,)."""
        rings = self._rings.get(camera)
        if rings is None:
            return {f: np.zeros(0) for f in self.FIELDS + ("freeze", "scheduled")}
        return {f: r.values() for f, r in rings.items()}

    def values_cm(self, camera: str, field: str = "sync_error_cm") -> np.ndarray:
        """shape (n,) of one field over ``camera``'s samples [cm]."""
        if field not in self.FIELDS:
            raise ValidationError(f"unknown field {field!r}; valid: {self.FIELDS}", reason="field")
        return self.arrays(camera)[field]
