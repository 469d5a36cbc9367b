"""``teleop record``: teleoperate without delay and record each demonstration of a task into a dataset.

The operator station runs as ``teleop operator`` does (commands at 100 Hz, video, e-stop); the input source is
wrapped (:class:`RecordingSource`) so that every command the station sends also goes through a
:class:`operator_station.demonstrations.DemonstrationCutter`. Each demonstration, once its end is known, is
appended to the dataset directory (:func:`shared.dataset.append_trajectories`, ``train`` split by default)
with the task label, the input kind and its motion boundaries, by a writer thread so the command loop never
waits for the disk; a demonstration still in progress when the recording stops is dropped.
"""

from __future__ import annotations

import json
import logging
import queue
import re
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from operator_station.demonstrations import CutterConfig, Demonstration, DemonstrationCutter
from operator_station.inputs.base import InputSource
from operator_station.inputs.live import LiveSource
from operator_station.retargeting import HUMAN_CHANNELS
from operator_station.station import OperatorStationConfig
from operator_station.video_pipeline import VideoPipelineConfig
from shared.channels import CHANNEL_NAMES, N_CHANNELS
from shared.dataset import append_trajectories
from shared.errors import ConfigError
from shared.trajectory import Trajectory

__all__ = ["RecordingSource", "RecordConfig", "run_record"]

log = logging.getLogger(__name__)


class RecordingSource(InputSource):
    """Passes ``inner``'s commands through unchanged and hands every one to ``cutter`` (a live source's human
    sample appended after the 20 command values, so demonstrations keep the motion in human space too);
    completed demonstrations go to ``on_demo``."""

    def __init__(self, inner: InputSource, cutter: DemonstrationCutter, on_demo: Callable[[Demonstration], None]) -> None:
        self.inner, self.cutter, self.on_demo = inner, cutter, on_demo
        self.channels = inner.channels

    def start(self, t0_ns: int) -> None:
        self.inner.start(t0_ns)

    def sample(self, t_ns: int) -> np.ndarray | None:
        v = self.inner.sample(t_ns)
        if v is not None:
            use = self.inner.last_use() if isinstance(self.inner, LiveSource) else None
            row = v if use is None else np.concatenate([v, use.human])
            for d in self.cutter.update(t_ns, row):
                self.on_demo(d)
        return v

    @property
    def finished(self) -> bool:
        return self.inner.finished

    def close(self) -> None:
        self.inner.close()


@dataclass(frozen=True)
class RecordConfig:
    """What to record: the task label, where, which split, and when to stop.

    Attributes:
        out_dir: the dataset directory (created; appended to if it holds a dataset).
        task: the task label of every demonstration.
        input_kind: the input named on the command line (kept in each trajectory's meta).
        split: ``"train"`` or ``"test"``.
        max_demos: stop after this many demonstrations (None: by duration or Ctrl-C).
        cutter: the onset/end rule and the rest kept around each demonstration.
    """

    out_dir: Path
    task: str
    input_kind: str = ""
    split: str = "train"
    max_demos: int | None = None
    cutter: CutterConfig = field(default_factory=CutterConfig)

    def __post_init__(self) -> None:
        object.__setattr__(self, "out_dir", Path(self.out_dir))
        if not re.fullmatch(r"[A-Za-z0-9_-]+", self.task or ""):
            raise ConfigError(f"--task {self.task!r}: a task name is letters, digits, _ and - (e.g. BottleTable)")
        if self.split not in ("train", "test"):
            raise ConfigError(f"--split {self.split!r}: valid: train, test")
        if self.max_demos is not None and self.max_demos < 1:
            raise ConfigError(f"--demos {self.max_demos!r} must be >= 1")


def _first_index(out_dir: Path, task: str) -> int:
    """1 + the largest index of ``<task>_rec<NNNN>`` already in the dataset (0 if none)."""
    mpath = out_dir / "manifest.json"
    if not mpath.exists():
        return 0
    names = [e.get("name", "") for e in json.loads(mpath.read_text(encoding="utf-8")).get("trajectories", [])]
    idx = [int(n.rsplit("_rec", 1)[1]) for n in names if n.startswith(f"{task}_rec") and n.rsplit("_rec", 1)[1].isdigit()]
    return max(idx, default=-1) + 1


def _writer(rc: RecordConfig, demos: "queue.SimpleQueue[Demonstration | None]", written: list[str]) -> None:
    k = _first_index(rc.out_dir, rc.task)
    while True:
        d = demos.get()
        if d is None:
            return
        name = f"{rc.task}_rec{k:04d}"
        meta = {"source": "teleop record", "input": rc.input_kind, "motion_start_s": d.motion_start_s,
                "motion_end_s": d.motion_end_s, "recorded_unix_s": round(time.time(), 3)}  # fmt: skip
        robot = Trajectory(d.t_s, d.values[:, :N_CHANNELS], CHANNEL_NAMES, task=rc.task, name=name, meta=meta)
        human = None
        if d.values.shape[1] == N_CHANNELS + len(HUMAN_CHANNELS):
            human = {name: Trajectory(d.t_s, d.values[:, N_CHANNELS:], HUMAN_CHANNELS, task=rc.task, name=name,
                                      meta={"space": "human"})}  # fmt: skip
        append_trajectories(rc.out_dir, [robot], split=rc.split, human=human, manifest_defaults={"preset": "recorded"})
        log.info("recorded %s: motion %.2f s (%d samples) -> %s", name, d.motion_end_s - d.motion_start_s,
                 len(d.t_s), rc.out_dir)  # fmt: skip
        print(f"record: demonstration {name} ({d.motion_end_s - d.motion_start_s:.1f} s of motion)", flush=True)
        written.append(name)
        k += 1


def run_record(cfg: OperatorStationConfig, source: InputSource, video: VideoPipelineConfig, rc: RecordConfig, *,
               duration_s: float | None = None, stop: threading.Event | None = None,
               estop_requests: "queue.SimpleQueue[bool] | None" = None) -> dict[str, Any]:  # fmt: skip
    """Teleoperate with ``source`` and record demonstrations until ``rc.max_demos``, ``duration_s``, ``stop`` or
    the end of the source. Returns the station's statistics with ``"recorded"``: the trajectory names written."""
    from operator_station.video_session import run_with_video

    stop = stop or threading.Event()
    demos: "queue.SimpleQueue[Demonstration | None]" = queue.SimpleQueue()
    written: list[str] = []
    n_done = [0]

    def on_demo(d: Demonstration) -> None:
        demos.put(d)
        n_done[0] += 1
        if rc.max_demos is not None and n_done[0] >= rc.max_demos:
            stop.set()

    cutter = DemonstrationCutter(rc.cutter)
    writer = threading.Thread(target=_writer, args=(rc, demos, written), name="record-writer", daemon=True)
    writer.start()
    try:
        stats = run_with_video(cfg, RecordingSource(source, cutter, on_demo), video, duration_s=duration_s, stop=stop,
                               estop_requests=estop_requests)  # fmt: skip
    finally:
        demos.put(None)
        writer.join(timeout=30.0)
    if cutter.in_motion:
        log.warning("a demonstration was still in progress when the recording stopped: not recorded")
    stats["recorded"] = list(written)
    stats["dropped_short"] = cutter.dropped_short
    return stats
