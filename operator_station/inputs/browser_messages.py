"""The console's WebSocket messages from the browser: their schema, and the check every one of them passes.

The page sends JSON text messages (never binary), each an object with a ``type``:

* ``{"type": "input", "seq": 7, "source": "pointer" | "gamepad", "l_hand": [x, y, z], "r_hand": [x, y, z],
  "waist_dz_m": dz, "torso_pitch_rad": p}``: the hand targets the person dragged in the view of the robot's
  workspace (robot frame: x forward, y left, z up, origin on the floor between the feet; metres), the waist
  height offset from the robot's nominal stance [m] and the torso lean [rad] (keys or gamepad);
* ``{"type": "input", "seq": 8, "source": "xr", "head": [16 numbers], "l_grip": [16] | null, "r_grip": [16] |
  null}``: WebXR poses as 4x4 matrices in column-major order (``XRRigidTransform.matrix``) in the
  ``local-floor`` reference space (metres; x right, y up, -z forward of where the person stood at the start);
* ``{"type": "estop", "engage": true | false}``: the e-stop button (or the space bar) and its explicit reset.

:func:`parse_message` is pure: it takes the raw message and returns a frozen :class:`InputMessage` or
:class:`EStopMessage`, or raises :class:`shared.errors.DecodeError` whose ``reason`` is the counter key
("oversized", "binary", "json", "schema", "type", "nan", "range") and whose text says what was wrong.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from shared.channels import channel
from shared.errors import DecodeError

__all__ = [
    "MAX_MESSAGE_BYTES",
    "WAIST_DZ_RANGE_M",
    "TORSO_PITCH_RANGE_RAD",
    "InputMessage",
    "EStopMessage",
    "parse_message",
]

#: the largest message accepted [bytes] (an XR message with three matrices is about 1.2 kB)
MAX_MESSAGE_BYTES = 4096
#: waist height offset a person may ask for, from the nominal stance [m]
WAIST_DZ_RANGE_M = (-0.15, 0.05)
#: torso lean a person may ask for [rad] (iCub torso_pitch limits: -0.35 .. 1.22)
TORSO_PITCH_RANGE_RAD = (-0.3, 0.8)
#: XR positions farther than this from the reference space's origin are absurd [m]
_XR_MAX_M = 5.0
_INPUT_KEYS = {
    "pointer": {"type", "seq", "source", "l_hand", "r_hand", "waist_dz_m", "torso_pitch_rad", "t_client_ms"},
    "gamepad": {"type", "seq", "source", "l_hand", "r_hand", "waist_dz_m", "torso_pitch_rad", "t_client_ms"},
    "xr": {"type", "seq", "source", "head", "l_grip", "r_grip", "t_client_ms"},
}


@dataclass(frozen=True, eq=False)
class InputMessage:
    """One validated input sample from the page.

    Attributes:
        seq: the page's sequence number (increasing within one connection).
        source: "pointer", "gamepad" or "xr".
        l_hand, r_hand: (pointer, gamepad) hand targets in the robot frame, shape (3,) [m], read-only.
        waist_dz_m: (pointer, gamepad) waist height offset from the nominal stance [m].
        torso_pitch_rad: (pointer, gamepad) torso lean, > 0 forward [rad].
        head, l_grip, r_grip: (xr) poses T_floor_device, shape (4, 4) (row-major here), read-only; the grips
            may be None (controller not tracked).
    """

    seq: int
    source: str
    l_hand: np.ndarray | None = None
    r_hand: np.ndarray | None = None
    waist_dz_m: float = 0.0
    torso_pitch_rad: float = 0.0
    head: np.ndarray | None = None
    l_grip: np.ndarray | None = None
    r_grip: np.ndarray | None = None


@dataclass(frozen=True)
class EStopMessage:
    """The e-stop button (``engage=True``) or its explicit reset (``engage=False``)."""

    engage: bool


def _number(obj: Mapping[str, Any], key: str, lo: float, hi: float) -> float:
    v = obj.get(key)
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise DecodeError(f"{key!r} must be a number, got {type(v).__name__}", reason="schema")
    if not math.isfinite(v):
        raise DecodeError(f"{key!r} is not finite ({v!r})", reason="nan")
    if not lo <= v <= hi:
        raise DecodeError(f"{key!r} = {v!r} is outside [{lo}, {hi}]", reason="range")
    return float(v)


def _vector(obj: Mapping[str, Any], key: str, n: int) -> np.ndarray:
    v = obj.get(key)
    if not isinstance(v, list) or len(v) != n:
        raise DecodeError(f"{key!r} must be a list of {n} numbers", reason="schema")
    if any(isinstance(x, bool) or not isinstance(x, (int, float)) for x in v):
        raise DecodeError(f"{key!r} must hold numbers only", reason="schema")
    a = np.array(v, dtype=np.float64)
    if not np.all(np.isfinite(a)):
        raise DecodeError(f"{key!r} has non-finite values", reason="nan")
    a.setflags(write=False)
    return a


def _hand(obj: Mapping[str, Any], key: str) -> np.ndarray:
    """A hand target (3,) [m] within the plausibility bounds of the hand channels (shared.channels)."""
    a = _vector(obj, key, 3)
    for i, axis in enumerate("xyz"):
        c = channel(f"{key}_{axis}")
        if not c.lower <= a[i] <= c.upper:
            raise DecodeError(f"{key}[{i}] ({axis}) = {a[i]!r} m is outside [{c.lower}, {c.upper}] m", reason="range")
    return a


def _pose(obj: Mapping[str, Any], key: str, *, optional: bool) -> np.ndarray | None:
    """A rigid transform from 16 column-major numbers, as (4, 4) row-major; None when optional and null."""
    if optional and obj.get(key) is None:
        return None
    T = _vector(obj, key, 16).reshape(4, 4).T.copy()
    R = T[:3, :3]
    if not np.allclose(T[3], (0.0, 0.0, 0.0, 1.0), atol=1e-6):
        raise DecodeError(f"{key!r} is not a rigid transform (last row {T[3].tolist()})", reason="range")
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-3) or np.linalg.det(R) < 0:
        raise DecodeError(f"{key!r} has a rotation part that is not a rotation", reason="range")
    if np.linalg.norm(T[:3, 3]) > _XR_MAX_M:
        raise DecodeError(f"{key!r} is {np.linalg.norm(T[:3, 3]):.1f} m from the origin (> {_XR_MAX_M} m)", reason="range")
    T.setflags(write=False)
    return T


def _input(obj: Mapping[str, Any]) -> InputMessage:
    source = obj.get("source")
    if source not in _INPUT_KEYS:
        raise DecodeError(f"input 'source' must be one of {sorted(_INPUT_KEYS)}, got {source!r}", reason="schema")
    extra = set(obj) - _INPUT_KEYS[source]
    if extra:
        raise DecodeError(f"unknown keys in a {source} input: {sorted(extra)}", reason="schema")
    seq = obj.get("seq")
    if isinstance(seq, bool) or not isinstance(seq, int) or not 0 <= seq < 2**53:
        raise DecodeError(f"'seq' must be an integer in [0, 2**53), got {seq!r}", reason="schema")
    if "t_client_ms" in obj:
        _number(obj, "t_client_ms", 0.0, 1e15)  # the page's clock (performance.now()): only checked
    if source == "xr":
        return InputMessage(seq, source, head=_pose(obj, "head", optional=False),
                            l_grip=_pose(obj, "l_grip", optional=True), r_grip=_pose(obj, "r_grip", optional=True))
    return InputMessage(seq, source, l_hand=_hand(obj, "l_hand"), r_hand=_hand(obj, "r_hand"),
                        waist_dz_m=_number(obj, "waist_dz_m", *WAIST_DZ_RANGE_M),
                        torso_pitch_rad=_number(obj, "torso_pitch_rad", *TORSO_PITCH_RANGE_RAD))  # fmt: skip


def parse_message(raw: str | bytes, *, max_bytes: int = MAX_MESSAGE_BYTES) -> InputMessage | EStopMessage:
    """Check one WebSocket message from the page (module docstring for the schema).

    Args:
        raw: the message as received: ``str`` for a text frame, ``bytes`` for a binary one (refused).
        max_bytes: the largest message accepted [bytes].

    Raises:
        DecodeError: the message is refused; ``reason`` is the counter key, the text says why.
    """
    if isinstance(raw, (bytes, bytearray, memoryview)):
        raise DecodeError("binary messages are not accepted: send JSON text", reason="binary")
    if len(raw) > max_bytes:
        raise DecodeError(f"message of {len(raw)} characters exceeds {max_bytes}", reason="oversized")
    try:
        obj = json.loads(raw, parse_constant=lambda c: float("nan"))
    except (ValueError, RecursionError) as e:
        raise DecodeError(f"not JSON: {e}", reason="json") from None
    if not isinstance(obj, dict):
        raise DecodeError(f"a message must be a JSON object, got {type(obj).__name__}", reason="schema")
    kind = obj.get("type")
    if kind == "input":
        return _input(obj)
    if kind == "estop":
        if set(obj) != {"type", "engage"} or not isinstance(obj["engage"], bool):
            raise DecodeError("an estop message is exactly {\"type\": \"estop\", \"engage\": true|false}", reason="schema")
        return EStopMessage(bool(obj["engage"]))
    raise DecodeError(f"unknown message type {kind!r}; valid: 'input', 'estop'", reason="type")
