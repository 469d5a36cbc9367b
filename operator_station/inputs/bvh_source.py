"""``--input bvh:FILE[:MAPPING.json]``: a BVH file played as a live operator.

The file is parsed and mapped once when the source is built (so a malformed file or mapping is refused before
the station starts, with the line and the problem), then a player thread offers one human sample per frame at
the file's frame rate, as a device would (:class:`operator_station.inputs.live.LiveSource`).

**Mapping** (a JSON file; the default, ``bvh_mvn.json`` beside this module, is for Xsens MVN's BVH export)::

    {"unit_m": 0.01,             # metres per file length unit (MVN: centimetres)
     "up_axis": "+y",            # the file's axis pointing up
     "forward_axis": "+z",       # the axis the person faces at rest
     "segments": {"t8": "Chest4", "head": "Head", "l_upper_arm": "LeftShoulder", ...}}

``segments`` names, for each of :data:`operator_station.inputs.skeleton.REQUIRED_SEGMENTS`, the BVH joint at
that segment's proximal joint (upper arm: the shoulder joint, forearm: the elbow, hand: the wrist, upper leg:
the hip, foot: the ankle; t8: the upper chest, head: the head). Positions are converted to the skeleton's Z-up
frame (x forward, y = up x forward, z up) and to metres, and lifted so that the lowest joint or end site of
the first frame is on the floor (z = 0). The arms' long axes are taken from the child joints' offsets.
"""

from __future__ import annotations

import json
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from operator_station.human_body import HumanBody
from operator_station.inputs.base import InputSource, register_source
from operator_station.inputs.bvh import BvhMotion, forward_kinematics, parse_bvh
from operator_station.inputs.live import LiveInputConfig, LiveSource
from operator_station.inputs.skeleton import REQUIRED_SEGMENTS, human_channels_from_pose
from operator_station.retargeting import HUMAN_CHANNELS
from shared.errors import ConfigError, DecodeError

__all__ = ["DEFAULT_MAPPING", "BvhMapping", "load_mapping", "bvh_human_samples", "BvhSource", "bvh_source"]

#: the mapping used when none is given (Xsens MVN's BVH export)
DEFAULT_MAPPING = Path(__file__).with_name("bvh_mvn.json")
_AXES = {"+x": (0, 1.0), "-x": (0, -1.0), "+y": (1, 1.0), "-y": (1, -1.0), "+z": (2, 1.0), "-z": (2, -1.0)}
#: the child whose offset gives an arm segment's long axis
_CHILD = {"l_upper_arm": "l_forearm", "l_forearm": "l_hand", "r_upper_arm": "r_forearm", "r_forearm": "r_hand"}


@dataclass(frozen=True)
class BvhMapping:
    """How a BVH skeleton maps to the skeleton segments (module docstring).

    Attributes:
        unit_m: metres per file length unit.
        up_axis, forward_axis: the file's up and forward axes (``"+x"``, ``"-y"``, ...).
        segments: skeleton segment -> BVH joint name.
    """

    unit_m: float = 0.01
    up_axis: str = "+y"
    forward_axis: str = "+z"
    segments: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not 1e-5 <= self.unit_m <= 10.0:
            raise ConfigError(f"BVH mapping: unit_m = {self.unit_m!r} must be in [1e-5, 10] m per file unit")
        for name in ("up_axis", "forward_axis"):
            if getattr(self, name) not in _AXES:
                raise ConfigError(f"BVH mapping: {name} = {getattr(self, name)!r}; valid: {', '.join(_AXES)}")
        if _AXES[self.up_axis][0] == _AXES[self.forward_axis][0]:
            raise ConfigError(f"BVH mapping: up_axis {self.up_axis!r} and forward_axis {self.forward_axis!r} must "
                              "be different axes")  # fmt: skip
        missing = [s for s in REQUIRED_SEGMENTS if s not in self.segments]
        if missing:
            raise ConfigError(f"BVH mapping: segments lacks {', '.join(missing)} (give the BVH joint of each)")

    def axes(self) -> np.ndarray:
        """C (3, 3) with p_skeleton = C @ p_file (rows: forward, left = up x forward, up)."""
        f, u = np.zeros(3), np.zeros(3)
        f[_AXES[self.forward_axis][0]] = _AXES[self.forward_axis][1]
        u[_AXES[self.up_axis][0]] = _AXES[self.up_axis][1]
        return np.stack([f, np.cross(u, f), u])


def load_mapping(path: str | Path | None = None) -> BvhMapping:
    """Read a mapping file (default :data:`DEFAULT_MAPPING`); ConfigError naming the file and the problem."""
    p = Path(path) if path else DEFAULT_MAPPING
    try:
        raw = json.loads(p.read_text(encoding="utf-8"))
    except OSError as e:
        raise ConfigError(f"cannot read the BVH mapping {p}: {e}") from e
    except json.JSONDecodeError as e:
        raise ConfigError(f"BVH mapping {p}: line {e.lineno}: invalid JSON ({e.msg})") from e
    if not isinstance(raw, dict) or not isinstance(raw.get("segments"), dict):
        raise ConfigError(f"BVH mapping {p}: needs an object with \"segments\": {{segment: joint name}}")
    known = {"unit_m", "up_axis", "forward_axis", "segments"}
    extra = sorted(k for k in raw if k not in known and not k.startswith("_"))
    if extra:
        raise ConfigError(f"BVH mapping {p}: unknown keys {extra}; valid: {sorted(known)}")
    try:
        return BvhMapping(**{k: v for k, v in raw.items() if k in known})
    except TypeError as e:
        raise ConfigError(f"BVH mapping {p}: {e}") from e


def bvh_human_samples(motion: BvhMotion, mapping: BvhMapping, body: HumanBody = HumanBody(), *,
                      source: str = "<bvh>") -> np.ndarray:  # fmt: skip
    """Every frame of ``motion`` as a human sample, shape (n_frames, len(HUMAN_CHANNELS)) (m, rad).

    Raises:
        DecodeError: a mapped joint is not in the file, or a frame's pose is degenerate (the frame is named).
    """
    idx = {seg: motion.index(joint) for seg, joint in mapping.segments.items() if seg in REQUIRED_SEGMENTS}
    pos, rot = forward_kinematics(motion)
    C = mapping.axes()
    end_sites = [motion.joints[i].end_site is not None for i in range(len(motion.joints))]
    tips = [pos[0, i] + rot[0, i] @ motion.joints[i].end_site for i, e in enumerate(end_sites) if e]
    floor = min(float((C @ p)[2]) for p in list(pos[0]) + tips) * mapping.unit_m
    distal = {}
    for seg, child in _CHILD.items():
        off = motion.joints[idx[child]].offset
        if motion.joints[idx[child]].parent != idx[seg]:
            raise DecodeError(f"{source}: mapped joint {mapping.segments[child]!r} is not a child of "
                              f"{mapping.segments[seg]!r}; check the mapping's segments", reason="bvh")  # fmt: skip
        distal[seg] = C @ off
    out = np.empty((pos.shape[0], len(HUMAN_CHANNELS)))
    lift = np.array([0.0, 0.0, floor])
    for k in range(pos.shape[0]):
        p = {s: mapping.unit_m * (C @ pos[k, i]) - lift for s, i in idx.items()}
        r = {s: C @ rot[k, i] @ C.T for s, i in idx.items()}
        try:
            out[k] = human_channels_from_pose((p, r), body, distal_axes=distal)
        except DecodeError as e:
            raise DecodeError(f"{source}: frame {k}: {e}", reason="bvh") from e
    return out


class BvhSource(LiveSource):
    """Plays the frames of a BVH file in real time as live input.

    Args:
        path: the .bvh file.
        mapping: a mapping file (default :data:`DEFAULT_MAPPING`).
        loop: start again after the last frame (else the source finishes there).
        config: staleness and retargeting.
        now_ns: clock stamping arrivals [ns]; sleep: how the player waits (injected for tests).
    """

    def __init__(self, path: str | Path, *, mapping: str | Path | None = None, loop: bool = False,
                 config: LiveInputConfig | None = None, now_ns: Callable[[], int] = time.monotonic_ns) -> None:  # fmt: skip
        super().__init__(config, now_ns=now_ns, name="bvh")
        p = Path(path)
        try:
            text = p.read_text(encoding="utf-8", errors="strict")
        except (OSError, UnicodeDecodeError) as e:
            raise ConfigError(f"cannot read the BVH file {p}: {e}") from e
        self.motion = parse_bvh(text, source=str(p))
        self.human = bvh_human_samples(self.motion, load_mapping(mapping), self.config.retargeting.human, source=str(p))
        self.loop = loop
        self.frames_played = 0

    def _receive(self, stop: threading.Event) -> None:
        period_ns = int(round(self.motion.frame_time_s * 1e9))
        t0 = self._now_ns()
        k = 0
        while not stop.is_set():
            i = k % len(self.human)
            if k >= len(self.human) and not self.loop:
                return
            due = t0 + k * period_ns
            wait_ns = due - self._now_ns()
            if wait_ns > 0 and stop.wait(wait_ns * 1e-9):
                return
            self.offer(self.human[i])
            self.frames_played += 1
            k += 1

    @property
    def duration_s(self) -> float:
        """Length of one play-through [s]."""
        return len(self.human) * self.motion.frame_time_s


def bvh_args(arg: str) -> dict[str, Any]:
    """``bvh:FILE[:MAPPING.json]``."""
    if not arg:
        raise ConfigError("--input bvh needs a file: --input bvh:FILE.bvh (or bvh:FILE.bvh:MAPPING.json)")
    path, _, mapping = arg.rpartition(":") if arg.endswith(".json") else (arg, "", "")
    return {"path": path, "mapping": mapping or None}


@register_source("bvh", args=bvh_args)
def bvh_source(*, path: str, mapping: str | None = None, loop: bool = True, stale_after_s: float = 0.25) -> InputSource:
    """The BVH file at ``path`` played live (looping by default), mapped with ``mapping`` (default: MVN export)."""
    return BvhSource(path, mapping=mapping, loop=loop, config=LiveInputConfig(stale_after_s=stale_after_s))
