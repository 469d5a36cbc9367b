"""``teleop bench faults``: the fault campaign through the emulator and the real processes (issue 7, item 3).

Three processes on loopback, as in a deployment: the robot station (``teleop robot``, listening, with its two
cameras unless ``cameras=False``), the delay emulator (``netem``, paper profile by default) and the operator
station (``teleop operator``, synthetic operator with ``operator_rest_s`` between motions, its video jitter
buffer playing out at the announced L, its session recorded). Two probe sessions watch without taking part:
one joined to the robot's endpoint sees the robot's telemetry as it is produced (the ground truth: mode,
executed reference; each tick stamped on arrival at the probe with this machine's monotonic clock, under a
millisecond after the tick), one joined to the emulator's operator endpoint sees what reaches the operator
and injects the faults that come from the network side (profile switches, garbage). Faults are injected one after the other, each
followed by ``settle_s`` of normal operation (:data:`FAULTS`):

- ``baseline``: nothing for ``duration_s``: the same figures without a fault (what the machine's load alone
  does, e.g. frames dropped late by a starved operator station);
- ``loss_5``, ``loss_20``: Bernoulli loss both ways for ``duration_s``; ``loss_bursts``: Gilbert-Elliott bursts;
- ``outage_2s``: everything lost both ways for 2 s;
- ``delay_spike``: the forward and backward delays jump to 2.5 s constant for 3 s (beyond any jitter buffer
  chosen for the paper's profile);
- ``emulator_restart``, ``robot_restart``, ``operator_restart``: the process is stopped (SIGINT) and started
  again with the same arguments;
- ``operator_clock_step``, ``robot_clock_step``: that station's clock steps by +3 s (what an NTP step looks
  like; both scheduled when the process starts, so they come first in the order given);
- ``garbage_flood``: ``garbage_n`` malformed messages (not msgpack, NaN, out of range, wrong channel count,
  wrong type) on the command, e-stop, pong and announcement keys, as fast as they can be sent.

With cameras the faults start once the video reaching the operator carries a converged clock estimate (the
jitter buffer plays out at L only from then on). With the prescient policy the window after a fault lasts
``settle_s`` and, when the robot is not compensating yet, until it is, or ``recognition_grace_s`` after it
recognised a motion without compensating, or ``compensation_wait_s`` more (:func:`_wait_for_compensation`).

Figures per fault (from the probes and the stations' statistics; see :func:`fault_figures`):
``time_to_safe_stop_ms`` (fault start to the first tick in ``stopped``, when the fault made the robot stop),
``time_to_stop_decision_ms`` (to the first tick that was not ``running``), ``time_to_resume_s`` (fault end to
``running`` again), ``time_to_resume_compensation_s`` (fault end to a blend weight >= 0.95, prescient policy
only), ``time_to_recognition_s`` (fault end to a running tick with a recognised task) and
``fallback_ticks_after_fault`` (ticks per fallback reason until compensating again: why it was not),
``longest_freeze_s`` (longest gap between telemetry messages reaching the operator side: what the operator's
view of the robot's state froze for), ``modes`` seen by the robot, and ``operator_saw`` (the operator
station's own display of the robot: mode, e-stop state, presence changes; and each video freeze of at least
:data:`VIDEO_FREEZE_SHOWN_S` with its camera and length). The video figures, from the operator's session
recording over the window (:mod:`lab.video_windows`, the jitter buffer's definitions): ``late_dropped_fraction``
(frames dropped late / frames received), ``frames_lost``, ``video_freezes`` and ``video_longest_freeze_s`` [s],
and the detail in ``video``; ``video_check`` compares them over each operator process's whole run with its jitter
buffer's final counters. Campaign figures: ``crashes`` (a
process that exited unexpectedly or with a non-zero code), ``bad_commands_executed`` (executed references that
are non-finite, outside the channel bounds, or carry a garbage marker value), ``commands_sent`` /
``commands_accepted`` / ``commands_lost``.

The robot probe's per-tick policy facts (:data:`TICK_INFO_KEYS`) are written to ``robot_ticks.jsonl`` in the work
directory, beside the stations' logs, statistics and the operator's recordings.
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from shared.errors import ConfigError, PrescientError
from lab.machine_floor import FloorRun, add_floor_arguments, floor_config_from_args, floor_lines
from lab.video_windows import CameraStream, freeze_episodes, video_window_figures

__all__ = ["FaultSpec", "FAULTS", "CI_SUBSET", "FaultCampaignConfig", "run_campaign", "fault_figures", "main"]

#: telemetry facts of each robot tick kept in ``robot_ticks.jsonl`` (what the policy did and why)
TICK_INFO_KEYS = ("mode", "blend_weight", "fallback_reason", "uncompensated_reason", "in_motion", "task", "phase",
                  "tau_f_s", "tau_b_hat_s", "compensated", "deadman")

#: with cameras, how much later the clock steps are scheduled (the clock estimate must converge first) [s]
VIDEO_CONVERGE_ALLOW_S = 10.0

#: how long a station may take to shut down cleanly after SIGINT before it is terminated (and counted as a
#: crash) [s]: the robot station with its cameras and the prescient policy took more than 5 s on the loaded
#: 2-core test machine
STOP_GRACE_S = 20.0

#: extra observation after a clock step: the clock-offset estimate's time to follow it, and its effects [s]
CLOCK_STEP_FOLLOW_S = 15.0

#: video freezes at least this long are listed in "operator_saw" (all of them are counted in the figures) [s]
VIDEO_FREEZE_SHOWN_S = 0.2

GARBAGE_MARKER = 1e3  # [m] the out-of-range garbage's value on channel 4: an executed reference never has it


@dataclass(frozen=True)
class FaultSpec:
    """One fault: ``name``, ``kind`` (how it is injected), ``duration_s`` (how long it lasts) and parameters."""

    name: str
    kind: str
    duration_s: float = 0.0
    params: dict[str, Any] = field(default_factory=dict)


def _loss(p: float) -> dict[str, Any]:
    return {"kind": "bernoulli", "p": p}


FAULTS: dict[str, FaultSpec] = {f.name: f for f in (
    FaultSpec("operator_clock_step", "operator_clock_step", 0.0, {"delta_s": 3.0}),
    FaultSpec("robot_clock_step", "robot_clock_step", 0.0, {"delta_s": 3.0}),
    FaultSpec("baseline", "none", 5.0),
    FaultSpec("loss_5", "profile", 5.0, {"loss": _loss(0.05)}),
    FaultSpec("loss_20", "profile", 5.0, {"loss": _loss(0.20)}),
    FaultSpec("loss_bursts", "profile", 5.0, {"loss": {"kind": "gilbert_elliott", "p_good_to_bad": 0.01,
                                                       "p_bad_to_good": 0.05, "loss_good": 0.0, "loss_bad": 1.0}}),
    FaultSpec("outage_2s", "profile", 2.0, {"loss": _loss(1.0)}),
    FaultSpec("delay_spike", "profile", 3.0, {"delay": {"kind": "constant", "delay_ms": 2500.0}}),
    FaultSpec("garbage_flood", "garbage", 1.0, {"n": 2000}),
    FaultSpec("emulator_restart", "restart", 0.0, {"process": "netem"}),
    FaultSpec("robot_restart", "restart", 0.0, {"process": "robot"}),
    FaultSpec("operator_restart", "restart", 0.0, {"process": "operator"}),
)}  # fmt: skip

#: the subset run in CI (short outage, garbage flood, one restart)
CI_SUBSET = ("outage_2s", "garbage_flood", "robot_restart")


@dataclass(frozen=True)
class FaultCampaignConfig:
    """Campaign settings.

    Attributes:
        faults: fault names in the order injected (keys of :data:`FAULTS`).
        profile: the emulator's normal profile (name or JSON file).
        seed: emulator seed.
        settle_s: normal operation before the first fault and after each one [s].
        policy: the robot's policy (``"delayed"``; ``"prescient"`` needs ``library``).
        library: trained task library for the prescient policy.
        startup_timeout_s: longest wait for a process to be ready [s].
        robot_id: key namespace.
        playout_latency_ms: the video playout latency L the operator announces (the robot's tau_b_hat; the
            prescient policy compensates only once it is known) [ms]: the paper profile's 750 ms backward delay
            plus a margin for rendering, encoding and the hops (capture time is taken before rendering; with
            cameras the median capture-to-arrival delay was 786 to 807 ms on the shared test machine, so 800 ms
            dropped a fifth of the frames late without any fault).
        cameras: the robot renders and sends its two cameras and the operator station plays them out through its
            jitter buffer, recording its session (the video figures); False runs the robot with ``--no-cameras``.
        operator_rest_s: rest between two of the synthetic operator's motions [s]; it must outlast the robot's
            2 s end-of-motion rule (robot_station/motion_segmentation.py) with room to spare, or the robot does
            not tell two motions apart, recognises the next one on a misaligned prefix and falls back (novelty).
        compensation_wait_s: with the prescient policy, how much longer than ``settle_s`` the campaign watches
            after a fault for compensation to resume [s]: the window ends once the robot compensates again, or
            ``recognition_grace_s`` after it recognised a motion without compensating, or after this wait.
        recognition_grace_s: time after a recognition for the blend weight to reach 0.95 (the 2 s sigmoid
            transition reaches it after 0.9 s) before the window ends without compensation [s].
    """

    faults: tuple[str, ...] = tuple(FAULTS)
    profile: str = "paper"
    seed: int = 0
    settle_s: float = 4.0
    policy: str = "delayed"
    library: str | None = None
    startup_timeout_s: float = 90.0
    robot_id: str = "icub"
    playout_latency_ms: float = 900.0
    cameras: bool = True
    operator_rest_s: float = 5.0
    compensation_wait_s: float = 20.0
    recognition_grace_s: float = 3.0

    def __post_init__(self) -> None:
        unknown = [f for f in self.faults if f not in FAULTS]
        if unknown:
            raise ConfigError(f"unknown faults {unknown}; valid: {', '.join(FAULTS)}")
        steps = [i for i, f in enumerate(self.faults) if FAULTS[f].kind.endswith("clock_step")]
        if steps != list(range(len(steps))):
            raise ConfigError("clock steps are scheduled at start-up: put them first in the fault order")
        if not 1.0 <= self.settle_s <= 120.0:
            raise ConfigError(f"settle_s must be in [1, 120] s, got {self.settle_s!r}")
        if self.policy not in ("delayed", "prescient"):
            raise ConfigError(f"policy must be 'delayed' or 'prescient', got {self.policy!r}")
        if self.policy == "prescient" and not self.library:
            raise ConfigError("the prescient policy needs library (a trained task library, teleop train)")
        if not 0.0 <= self.playout_latency_ms <= 10_000.0:
            raise ConfigError(f"playout_latency_ms must be in [0, 10000] ms, got {self.playout_latency_ms!r}")
        if not 2.5 <= self.operator_rest_s <= 30.0:
            raise ConfigError(f"operator_rest_s must be in [2.5, 30] s (longer than the robot's 2 s end-of-motion "
                              f"rule), got {self.operator_rest_s!r}")
        if not 0.0 <= self.compensation_wait_s <= 120.0 or not 0.5 <= self.recognition_grace_s <= 10.0:
            raise ConfigError(f"compensation_wait_s must be in [0, 120] s and recognition_grace_s in [0.5, 10] s, got "
                              f"{self.compensation_wait_s!r} and {self.recognition_grace_s!r}")


# ---------------------------------------------------------------------------------------------------- figures
def fault_figures(ticks: np.ndarray, modes: Sequence[str], blend: np.ndarray, t_start_ns: int, t_end_ns: int,
                  t_window_end_ns: int, operator_arrivals_ns: np.ndarray, *, tasks: Sequence[str] | None = None,
                  reasons: Sequence[str] | None = None) -> dict[str, Any]:  # fmt: skip
    """Figures of one fault from the robot's tick stream and the operator side's telemetry arrivals (pure).

    Args:
        ticks: robot tick times (n,) [ns], increasing, on the same clock as the fault times.
        modes: the robot's mode at each tick (n,).
        blend: the blend weight at each tick (n,) (NaN where not reported).
        t_start_ns, t_end_ns: when the fault started and ended [ns].
        t_window_end_ns: end of the observation window (end + settle) [ns].
        operator_arrivals_ns: arrival times of telemetry at the operator side (m,) [ns], increasing.
        tasks: the task the policy recognised at each tick (n,) ("" or None when none); gives
            ``time_to_recognition_s`` (fault end to the first running tick with a recognised task).
        reasons: the policy's fallback reason at each tick (n,) ("" when it may compensate); gives
            ``fallback_ticks_after_fault``: ticks per reason while running between the fault's end and
            compensating again (or the window's end): why the robot was not compensating.
    """
    mode_at = np.asarray(modes, dtype=object)
    w = (ticks >= t_start_ns) & (ticks < t_window_end_ns)
    out: dict[str, Any] = {"modes": sorted({str(m) for m in mode_at[w]})}

    def first(mask: np.ndarray, t_from: int) -> int | None:
        idx = np.flatnonzero(mask & (ticks >= t_from) & (ticks < t_window_end_ns))
        return int(ticks[idx[0]]) if idx.size else None

    not_running = np.array([m not in ("running",) for m in modes])
    stopped = np.array([m == "stopped" for m in modes])
    t_dec = first(not_running, t_start_ns)
    t_stop = first(stopped, t_start_ns)
    out["time_to_stop_decision_ms"] = None if t_dec is None else (t_dec - t_start_ns) * 1e-6
    out["time_to_safe_stop_ms"] = None if t_stop is None else (t_stop - t_start_ns) * 1e-6
    # resumed: the first running tick after the fault's end that is followed by running ticks only (or the
    # first after the last non-running one in the window)
    after = (ticks >= t_end_ns) & (ticks < t_window_end_ns)
    idx_nr = np.flatnonzero(not_running & after)
    idx_r = np.flatnonzero(~not_running & after)
    if idx_r.size:
        later = idx_r[idx_r > idx_nr[-1]] if idx_nr.size else idx_r
        out["time_to_resume_s"] = None if not later.size else max(0.0, (int(ticks[later[0]]) - t_end_ns) * 1e-9)
    else:
        out["time_to_resume_s"] = None
    # compensating again: the policy's output executed (running) with a blend weight >= 0.95 (the policy reports
    # its weight also while the station holds a stop, when its output is not executed)
    comp = np.flatnonzero(after & ~not_running & (np.nan_to_num(blend, nan=0.0) >= 0.95))
    out["time_to_resume_compensation_s"] = None if not comp.size else (int(ticks[comp[0]]) - t_end_ns) * 1e-9
    if tasks is not None:
        rec = np.flatnonzero(after & ~not_running & np.array([bool(k) for k in tasks], dtype=bool))
        out["time_to_recognition_s"] = None if not rec.size else (int(ticks[rec[0]]) - t_end_ns) * 1e-9
    if reasons is not None:
        t_comp = int(ticks[comp[0]]) if comp.size else t_window_end_ns
        sel = np.flatnonzero(after & ~not_running & (ticks < t_comp))
        counts: dict[str, int] = {}
        for i in sel:
            k = str(reasons[i]) or "compensating"
            counts[k] = counts.get(k, 0) + 1
        out["fallback_ticks_after_fault"] = dict(sorted(counts.items()))
    a = operator_arrivals_ns[(operator_arrivals_ns >= t_start_ns) & (operator_arrivals_ns < t_window_end_ns)]
    edges = np.concatenate([[t_start_ns], a, [t_window_end_ns]])
    out["longest_freeze_s"] = float(np.max(np.diff(edges)) * 1e-9)
    return out


# ---------------------------------------------------------------------------------------------------- probes
class _Probe:
    """A Zenoh session joined to one endpoint that records telemetry arrivals (and can publish)."""

    def __init__(self, endpoint: str, keys: Any, record_ticks: bool, watch_video: bool = False) -> None:
        from shared.transport import TransportConfig, open_session

        self.session = open_session(TransportConfig(connect=(endpoint,)))
        self.keys = keys
        self.record_ticks = record_ticks
        self.lock = threading.Lock()
        self.arrivals: list[int] = []
        self.ticks: list[tuple[int, str, float, bool]] = []  # (t_arrival_ns, mode, blend, bad reference)
        self.tick_info: list[dict[str, Any]] = []  # the policy's facts of each tick (TICK_INFO_KEYS), same order
        #: arrival of the first video frame carrying a converged clock estimate (from then on the operator's
        #: jitter buffer plays frames out at the fixed L) [ns, monotonic]
        self.t_video_converged_ns: int | None = None
        self.sub = self.session.declare_subscriber(keys.telemetry, self._on)
        self.video_sub = self.session.declare_subscriber(keys.video_all, self._on_video) if watch_video else None

    def _on_video(self, sample: Any) -> None:
        from shared.messages import VideoFrame

        if self.t_video_converged_ns is not None:
            return
        try:
            frame = VideoFrame.decode(sample.payload.to_bytes())
        except Exception:
            return
        if frame.clock.converged:
            self.t_video_converged_ns = time.monotonic_ns()

    def _on(self, sample: Any) -> None:
        from shared.channels import lower_bounds, upper_bounds
        from shared.messages import Telemetry, decode

        t = time.monotonic_ns()
        try:
            msg = decode(sample.payload.to_bytes())
        except Exception:
            return
        if not isinstance(msg, Telemetry):
            return
        with self.lock:
            self.arrivals.append(t)
            if self.record_ticks:
                ref = np.asarray(msg.reference, dtype=float)
                bad = (not np.all(np.isfinite(ref)) or bool(np.any(np.abs(ref - GARBAGE_MARKER) < 1e-6))
                       or bool(np.any(ref < lower_bounds() - 1e-6)) or bool(np.any(ref > upper_bounds() + 1e-6)))  # fmt: skip
                b = msg.info.get("blend_weight")
                # stamped on arrival (this probe is joined to the robot directly: under a millisecond after the
                # tick), not with t_robot_ns, which a step of the robot's clock would shift
                self.ticks.append((t, str(msg.info.get("mode", "")),
                                   float(b) if isinstance(b, (int, float)) else float("nan"), bad))  # fmt: skip
                self.tick_info.append({"t_ns": t, **{k: msg.info.get(k) for k in TICK_INFO_KEYS}})

    def close(self) -> None:
        try:
            self.sub.undeclare()
            if self.video_sub is not None:
                self.video_sub.undeclare()
        finally:
            self.session.close()


def _garbage(n: int) -> list[tuple[str, bytes]]:
    """``n`` malformed messages over the operator's keys (decodable-but-invalid and undecodable)."""
    from shared.channels import lower_bounds, upper_bounds
    from shared.messages import ClockPong, Command, new_run_id

    run_id = new_run_id()  # a run the robot never saw announced: refused before its values are even looked at
    mid = 0.5 * (lower_bounds() + upper_bounds())
    nan = mid.copy()
    nan[4] = np.nan
    far = mid.copy()
    far[4] = GARBAGE_MARKER
    kinds = [
        ("command", b"not msgpack \xc1"),
        ("command", Command(seq=10**9, t_operator_ns=0, values=nan, run_id=run_id).encode()),
        ("command", Command(seq=10**9 + 1, t_operator_ns=0, values=far, run_id=run_id).encode()),
        ("command", b"\x93\x01\x02"),  # msgpack, but not a message
        ("command", ClockPong(seq=1, t1_ns=0, t2_ns=0, t3_ns=0, run_id=run_id).encode()),  # wrong type
        ("estop", b"\xc1\xc1"),
        ("clock_pong", b"\x00" * 64),
        ("announce_operator", b"{}"),
    ]
    return [kinds[i % len(kinds)] for i in range(n)]


# ---------------------------------------------------------------------------------------------------- campaign
def run_campaign(cfg: FaultCampaignConfig, out_dir: Path, *, log: Callable[[str], None] = print,
                 progress: bool = True) -> dict[str, Any]:  # fmt: skip
    """Run the campaign (module docstring); returns the figures (also written to ``out_dir/faults.json``)."""
    from tqdm import tqdm

    from shared.keys import Keys
    from lab.process_group import ProcessGroup
    from lab.topology import Loopback, start_station

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    keys = Keys(cfg.robot_id)
    topo = Loopback.allocate()
    ep_robot, ep_op = topo.robot_ep, topo.operator_ep
    specs = [FAULTS[n] for n in cfg.faults]
    total_s = cfg.settle_s * (len(specs) + 1) + sum(
        s.duration_s + (8.0 if s.kind == "restart" else 0.0) + (CLOCK_STEP_FOLLOW_S if s.kind.endswith("clock_step") else 0.0)
        for s in specs)  # fmt: skip  (without start-up, the wait for a converged clock and the prescient extension)
    n_robot = n_op = 0
    robot_args = [*topo.robot_args(), "--policy", cfg.policy, "--robot-id", cfg.robot_id]
    if not cfg.cameras:
        robot_args.append("--no-cameras")
    if cfg.library:
        robot_args += ["--library", cfg.library]
    netem_args = [*topo.netem_args(cfg.profile), "--seed", str(cfg.seed), "--robot-id", cfg.robot_id, "--stats-period-s", "0"]  # fmt: skip
    clock_steps = [s for s in specs if s.kind == "operator_clock_step"]
    robot_step = next((s for s in specs if s.kind == "robot_clock_step"), None)
    # with cameras the robot's clock estimate converges (and the operator's video is played out at L) some
    # seconds after the operator starts: the clock steps come after that
    converge_allow_s = VIDEO_CONVERGE_ALLOW_S if cfg.cameras else 0.0
    # after the robot's loop starts: beyond the others' start-up and the operator clock step's window
    robot_step_at_s = 3 * cfg.settle_s + 15.0 + converge_allow_s + CLOCK_STEP_FOLLOW_S
    results: list[dict[str, Any]] = []
    intentional: set[int] = set()  # pids stopped on purpose
    stats_files: dict[str, list[Path]] = {"robot": [], "operator": []}
    recordings: list[Path] = []  # the operator stations' session recordings (video arrivals, display events)

    with ProcessGroup(out_dir / "logs") as group:

        def start_robot() -> Any:
            nonlocal n_robot
            n_robot += 1
            path = out_dir / f"robot_{n_robot}.json"
            stats_files["robot"].append(path)
            extra = []
            if n_robot == 1 and robot_step is not None:
                extra = ["--clock-step", f"{robot_step_at_s:.3f}:{robot_step.params['delta_s']}"]
            return start_station(group, f"robot_{n_robot}", "robot_station", [*robot_args, "--stats-json", str(path), *extra],
                                 timeout_s=cfg.startup_timeout_s)  # fmt: skip

        def start_operator(step_at_s: float | None) -> Any:
            nonlocal n_op
            n_op += 1
            path = out_dir / f"operator_{n_op}.json"
            stats_files["operator"].append(path)
            args = [*topo.operator_args(), "--robot-id", cfg.robot_id, "--stats-json", str(path), "--seed", str(n_op),
                    "--playout-latency-ms", f"{cfg.playout_latency_ms:g}", "--rest-s", f"{cfg.operator_rest_s:g}",
                    "--live-view", "none"]  # fmt: skip
            if cfg.cameras:
                recordings.append(out_dir / f"operator_{n_op}.mcap")
                args += ["--record-session", str(recordings[-1])]
            if step_at_s is not None:
                args += ["--clock-step", f"{step_at_s:.3f}:{clock_steps[0].params['delta_s']}"]
            return start_station(group, f"operator_{n_op}", "operator_station", args, timeout_s=cfg.startup_timeout_s)

        def start_netem(k: int) -> Any:
            return start_station(group, f"netem_{k}", "netem", netem_args, timeout_s=cfg.startup_timeout_s)

        log(f"faults: starting the robot station ({cfg.policy} policy), the emulator ({cfg.profile}) and the operator")
        procs = {"robot": start_robot()}
        t_robot_start = time.monotonic_ns()
        procs["netem"] = start_netem(1)
        # the operator's clock step is scheduled at launch: it is the first fault when asked for
        step_at = cfg.settle_s + 0.5 + converge_allow_s if clock_steps else None
        procs["operator"] = start_operator(step_at)
        t_op_start = time.monotonic_ns()  # the operator counts its clock step from its loop's start (ready line)
        robot_probe = _Probe(ep_robot, keys, record_ticks=True)
        op_probe = _Probe(ep_op, keys, record_ticks=False, watch_video=cfg.cameras)
        n_netem = 1
        bar = tqdm(total=len(specs), unit="fault", desc="faults", disable=not progress, file=sys.stderr)
        try:
            if cfg.cameras:
                # the operator's jitter buffer plays out at L only once the robot's clock estimate has converged
                # (before, frames pass straight through and no freeze can be told): the faults come after that
                deadline = time.monotonic() + cfg.startup_timeout_s
                while op_probe.t_video_converged_ns is None and time.monotonic() < deadline:
                    time.sleep(0.1)
                if op_probe.t_video_converged_ns is None:
                    raise PrescientError(f"no video frame with a converged clock estimate within {cfg.startup_timeout_s:g} s")
            if not specs or not specs[0].kind.endswith("clock_step"):  # a clock step waits for its own time
                time.sleep(cfg.settle_s)
            for spec in specs:
                log(f"faults: {spec.name}")
                t0 = time.monotonic_ns()
                if spec.kind == "operator_clock_step":
                    t0 = t_op_start + int(step_at * 1e9)  # type: ignore[operator]
                    time.sleep(max(0.0, (t0 - time.monotonic_ns()) * 1e-9) + 0.2)
                elif spec.kind == "robot_clock_step":
                    t0 = t_robot_start + int(robot_step_at_s * 1e9)
                    if time.monotonic_ns() > t0:
                        raise PrescientError("the robot's clock step came before the campaign reached it (slow start-up)")
                    time.sleep(max(0.0, (t0 - time.monotonic_ns()) * 1e-9) + 0.2)
                elif spec.kind == "profile":
                    from shared.delay_profiles import load_profile

                    base = load_profile(cfg.profile).to_dict()
                    faulty = json.loads(json.dumps(base))
                    faulty["name"] = f"{base.get('name', 'profile')}_{spec.name}"
                    for d in ("forward", "backward"):
                        faulty[d] = dict(faulty.get(d, {}))
                        if "loss" in spec.params:
                            faulty[d]["loss"] = spec.params["loss"]
                        if "delay" in spec.params:
                            faulty[d]["delay"] = spec.params["delay"]
                    op_probe.session.put(keys.netem_control, json.dumps(faulty))
                    t0 = time.monotonic_ns()
                    time.sleep(spec.duration_s)
                    op_probe.session.put(keys.netem_control, json.dumps({"profile": cfg.profile}))
                elif spec.kind == "none":
                    time.sleep(spec.duration_s)
                elif spec.kind == "garbage":
                    items = _garbage(int(spec.params["n"]))
                    t_end_flood = time.monotonic() + spec.duration_s
                    for key_name, payload in items:
                        op_probe.session.put(getattr(keys, key_name), payload)
                    time.sleep(max(0.0, t_end_flood - time.monotonic()))
                elif spec.kind == "restart":
                    which = spec.params["process"]
                    p = procs[which]
                    intentional.add(p.popen.pid)
                    p.stop(STOP_GRACE_S)
                    if which == "robot":
                        procs["robot"] = start_robot()
                    elif which == "netem":
                        time.sleep(1.0)
                        n_netem += 1
                        procs["netem"] = start_netem(n_netem)
                    else:
                        procs["operator"] = start_operator(None)
                t1 = time.monotonic_ns()
                if spec.kind.endswith("clock_step"):
                    # the robot's clock-offset estimate takes seconds to follow a step (2.8 to 3.6 s after a +3 s
                    # step of the operator's clock in three runs) and the video longer to recover: watch with room
                    time.sleep(CLOCK_STEP_FOLLOW_S)
                if spec.kind == "restart" and spec.params["process"] == "robot":
                    # with cameras the control loop starts a few seconds after the ready line (the render
                    # process comes up first): settle from its first tick on
                    _wait_for_tick(robot_probe, t1, cfg.startup_timeout_s)
                time.sleep(cfg.settle_s)
                if cfg.policy == "prescient":
                    _wait_for_compensation(robot_probe, t1, cfg)
                results.append({"fault": spec.name, "t_start_ns": t0, "t_end_ns": t1, "t_window_end_ns": time.monotonic_ns(),
                                "injected": asdict(spec)})  # fmt: skip
                bar.update(1)
        finally:
            bar.close()
            for name in ("operator", "netem", "robot"):
                if name in procs:
                    intentional.add(procs[name].popen.pid)
            codes = group.stop_all(STOP_GRACE_S)
            robot_probe.close()
            op_probe.close()
    crashes = [{"process": p.name, "exit_code": p.popen.returncode} for p in group.processes
               if p.popen.returncode not in (0, None) or p.popen.pid not in intentional]  # fmt: skip
    with robot_probe.lock:  # both lists were appended together: sort them by arrival with one order
        order = sorted(range(len(robot_probe.ticks)), key=lambda i: robot_probe.ticks[i][0])
        ticks_l = [robot_probe.ticks[i] for i in order]
        info_l = [robot_probe.tick_info[i] for i in order]
    with (out_dir / "robot_ticks.jsonl").open("w") as f:  # the policy's facts per tick, for diagnosis
        for e in info_l:
            f.write(json.dumps(e) + "\n")
    ticks = np.array([t[0] for t in ticks_l], dtype=np.int64)
    modes = [t[1] for t in ticks_l]
    blend = np.array([t[2] for t in ticks_l], dtype=float)
    bad = int(sum(t[3] for t in ticks_l))
    arrivals = np.array(sorted(op_probe.arrivals), dtype=np.int64)
    op_stats = [_read(p) for p in stats_files["operator"]]
    robot_stats = [_read(p) for p in stats_files["robot"]]
    tasks = [str(e.get("task") or "") for e in info_l]
    reasons = [str(e.get("fallback_reason") or "") for e in info_l]
    saw = [{**e, "t_mono_ns": _operator_to_mono(s, e["t_operator_ns"])} for s in op_stats if s for e in s.get("robot_seen", [])]
    op_steps = [int(st["mono_ns"]) for st in ((op_stats[0] or {}).get("operator_clock", {}).get("steps", []) if op_stats else [])]
    for r in results:  # the operator's clock step when it was made (its own record), not when it was planned
        if r["injected"]["kind"] == "operator_clock_step" and op_steps:
            r["t_start_planned_ns"] = r["t_start_ns"]
            r["t_start_ns"] = r["t_end_ns"] = op_steps[0]
    # the video: every operator process's jitter buffer, from its session recording
    streams: list[CameraStream] = []
    video_check = []
    for k, (path, st) in enumerate(zip(recordings, op_stats), start=1):
        if st is None or not path.exists():
            continue
        own = _camera_streams(path, st)
        streams += own
        whole = video_window_figures(own, -(2**62), 2**62)
        vb = st.get("video", {})
        video_check.append({
            "process": f"operator_{k}",
            "from_recording": {"received": whole.frames_received, "dropped": whole.late_dropped, "lost": whole.frames_lost,
                               "unresolved_at_end": whole.unresolved, "unscheduled_dropped": whole.unscheduled_dropped,
                               "duplicates": whole.duplicates, "freezes": whole.freezes,
                               "longest_freeze_ms": 1e3 * whole.longest_freeze_s},
            "jitter_buffer": {"received": vb.get("received"),
                              "dropped": None if vb.get("late_dropped") is None else vb["late_dropped"] + vb.get("overflow_dropped", 0),
                              "unscheduled_dropped": vb.get("unscheduled_dropped"),
                              "lost": vb.get("lost"), "duplicates": vb.get("duplicates"), "freezes": vb.get("freezes"),
                              "longest_freeze_ms": vb.get("longest_freeze_ms")},
        })  # fmt: skip
    episodes = [e for s in streams for e in freeze_episodes(s)]
    for r in results:
        r.update(fault_figures(ticks, modes, blend, r["t_start_ns"], r["t_end_ns"], r["t_window_end_ns"], arrivals,
                               tasks=tasks if cfg.policy == "prescient" else None,
                               reasons=reasons if cfg.policy == "prescient" else None))  # fmt: skip
        r["operator_saw"] = [{"t_from_fault_start_s": round((e["t_mono_ns"] - r["t_start_ns"]) * 1e-9, 3), "mode": e["mode"],
                              "estop": e["estop"], "presence": e["presence"]}
                             for e in saw if r["t_start_ns"] - 1e8 <= e["t_mono_ns"] <= r["t_window_end_ns"]]  # fmt: skip
        if streams:
            v = _video_figures(streams, r["t_start_ns"], r["t_window_end_ns"])
            r["video"] = v
            r["late_dropped_fraction"] = v["late_dropped_fraction"]
            r["frames_lost"] = v["frames_lost"]
            r["video_longest_freeze_s"] = v["longest_freeze_s"]
            r["video_freezes"] = v["freezes"]
            # what the operator's screen did: each freeze of at least VIDEO_FREEZE_SHOWN_S, with its length
            r["operator_saw"] += [{"t_from_fault_start_s": round((e.t_start_ns - r["t_start_ns"]) * 1e-9, 3), "video": "frozen",
                                   "camera": e.camera, "for_s": round(e.duration_ns * 1e-9, 3)}
                                  for e in episodes if r["t_start_ns"] <= e.t_start_ns < r["t_window_end_ns"]
                                  and e.duration_ns >= VIDEO_FREEZE_SHOWN_S * 1e9]  # fmt: skip
            r["operator_saw"].sort(key=lambda e: e["t_from_fault_start_s"])
        r["duration_s"] = (r["t_end_ns"] - r["t_start_ns"]) * 1e-9
    sent = sum(int(s.get("commands_sent", 0)) for s in op_stats if s)
    accepted = sum(int(s["counters"]["commands_accepted"]) for s in robot_stats if s)
    rejected: dict[str, int] = {}
    for s in robot_stats:
        if s:
            for k, v in s["counters"]["commands_rejected"].items():
                rejected[k] = rejected.get(k, 0) + v
            for k, v in s["link"].get("commands_rejected", {}).items():
                rejected[f"link_{k}"] = rejected.get(f"link_{k}", 0) + v
    figures = {
        "config": {**asdict(cfg), "library": Path(cfg.library).name if cfg.library else None},  # no host paths
        "crashes": len(crashes),
        "crashed": crashes,
        "exit_codes": codes,
        "bad_commands_executed": bad,
        "robot_ticks_observed": int(ticks.size),
        "commands_sent": sent,
        "commands_accepted": accepted,
        "commands_lost": sent - accepted,
        "commands_rejected": rejected,
        "stats_complete": all(s is not None for s in op_stats + robot_stats),
        "video_check": video_check,
        "video_converged_after_operator_start_s": None if op_probe.t_video_converged_ns is None
        else (op_probe.t_video_converged_ns - t_op_start) * 1e-9,
        "faults": results,
        "planned_s": total_s,
    }
    (out_dir / "faults.json").write_text(json.dumps(figures, indent=2, default=str) + "\n")
    return figures


def _wait_for_tick(probe: _Probe, t_after_ns: int, timeout_s: float) -> None:
    """Wait until a robot tick arriving after ``t_after_ns`` [ns, monotonic] is seen (at most ``timeout_s``)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        with probe.lock:
            if probe.ticks and probe.ticks[-1][0] > t_after_ns:
                return
        time.sleep(0.05)
    raise PrescientError(f"the restarted robot station published no telemetry within {timeout_s:g} s")


def _wait_for_compensation(probe: _Probe, t_end_ns: int, cfg: FaultCampaignConfig) -> None:
    """Keep watching after ``settle_s`` until the robot compensates again (running, blend weight >= 0.95 after
    ``t_end_ns``), or ``recognition_grace_s`` has passed since it recognised a motion without compensating, or
    ``settle_s + compensation_wait_s`` after the fault's end [ns, this machine's monotonic clock]."""
    deadline = t_end_ns + int((cfg.settle_s + cfg.compensation_wait_s) * 1e9)
    grace_ns = int(cfg.recognition_grace_s * 1e9)
    t_recognized: int | None = None
    i = 0
    while time.monotonic_ns() < deadline:
        with probe.lock:
            new = probe.tick_info[i:]
        i += len(new)
        for e in new:
            if e["t_ns"] < t_end_ns or e["mode"] != "running":
                continue
            b = e.get("blend_weight")
            if isinstance(b, (int, float)) and b >= 0.95:
                return
            if e.get("task") and t_recognized is None:
                t_recognized = int(e["t_ns"])
        if t_recognized is not None and time.monotonic_ns() - t_recognized > grace_ns:
            return
        time.sleep(0.1)


def _camera_streams(path: Path, stats: dict[str, Any]) -> list[CameraStream]:
    """The jitter buffer's input and output per camera from one operator session recording, on this machine's
    monotonic clock (the operator's offset and steps undone with its statistics)."""
    from shared.session_recorder import read_session

    rec = read_session(path, with_frames=False)
    mono = np.vectorize(lambda t: _operator_to_mono(stats, int(t)), otypes=[np.int64])
    display = rec.messages.get("/display", [])
    t_last = max([t for xs in rec.messages.values() for t, _ in xs] + [t for xs in rec.frame_index.values() for t, *_ in xs],
                 default=0)  # fmt: skip
    out = []
    for cam in sorted(set(rec.frame_index) | {m["camera"] for _, m in display}):
        fr = rec.frame_index.get(cam, [])
        ev = [m for _, m in display if m["camera"] == cam]
        out.append(CameraStream(
            camera=cam,
            arrival_ns=mono(np.array([f[0] for f in fr], dtype=np.int64)) if fr else np.zeros(0, np.int64),
            arrival_seq=np.array([f[2] for f in fr], dtype=np.int64),
            event_scheduled_ns=mono(np.array([m["scheduled_ns"] for m in ev], dtype=np.int64)) if ev else np.zeros(0, np.int64),
            event_kind_freeze=np.array([m["kind"] == "freeze" for m in ev], dtype=bool),
            event_seq=np.array([m["frame_seq"] for m in ev], dtype=np.int64),
            event_scheduled=np.array([m.get("latency_ns") is not None for m in ev], dtype=bool),
            t_stream_end_ns=int(mono(np.array([t_last], dtype=np.int64))[0]),
            arrival_capture_ns=np.array([f[1] for f in fr], dtype=np.int64),
        ))  # fmt: skip
    return out


def _video_figures(streams: list[CameraStream], t_start_ns: int, t_end_ns: int) -> dict[str, Any]:
    """The per-fault video figures (JSON-able) of the window, over every operator process's streams."""
    v = video_window_figures(streams, t_start_ns, t_end_ns)
    return {
        "frames_received": v.frames_received, "frames_shown": v.frames_shown, "late_dropped": v.late_dropped,
        "unscheduled_dropped": v.unscheduled_dropped, "duplicates": v.duplicates, "frames_lost": v.frames_lost,
        "late_dropped_fraction": v.late_dropped_fraction, "freezes": v.freezes,
        "longest_freeze_s": v.longest_freeze_s, "total_freeze_s": v.total_freeze_s,
    }  # fmt: skip


def _operator_to_mono(stats: dict[str, Any], t_operator_ns: int) -> int:
    """This machine's monotonic time of an operator-clock time, undoing the operator's artificial offset and
    clock steps (recorded in its statistics; drift is 0 in the campaign) [ns]."""
    oc = stats.get("operator_clock", {})
    t = int(t_operator_ns) - int(round(float(oc.get("offset_s", 0.0)) * 1e9))
    steps = sorted(oc.get("steps", []), key=lambda st: st["mono_ns"])
    cum = 0.0
    for st in steps:
        if t - cum - st["delta_ns"] >= st["mono_ns"]:  # this operator time is after the step
            cum += st["delta_ns"]
        else:
            break
    return int(t - cum)


def _read(p: Path) -> dict[str, Any] | None:
    try:
        return json.loads(p.read_text())
    except (OSError, json.JSONDecodeError):
        return None


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="teleop bench faults",
        description="Fault campaign through the emulator and the real robot and operator processes on loopback: "
        "a baseline window without a fault, loss (5 %, 20 %, bursts), a 2 s outage, a 2.5 s delay spike, emulator / "
        "robot / operator restarts, +3 s steps of the operator's and the robot's clocks and a flood of malformed "
        "messages, each followed by SETTLE seconds of normal "
        "operation. Prints and writes the figures: crashes, bad_commands_executed, time_to_safe_stop_ms and "
        "time_to_stop_decision_ms [ms] from the fault's start, time_to_resume_s [s] from its end, longest_freeze_s "
        "[s] of the telemetry reaching the operator, commands sent/accepted/lost, what the operator station showed, "
        "and (with the robot's cameras, the default) the operator's video over each fault's window: "
        "late_dropped_fraction (frames dropped late by the jitter buffer / frames received), frames_lost, the number of "
        "freezes and the longest [s]; with --policy prescient, time_to_resume_compensation_s and time_to_recognition_s "
        "[s] from the fault's end.",
    )
    p.add_argument("--json", metavar="PATH", required=True, help="write the figures here (JSON)")
    p.add_argument("--faults", default=",".join(FAULTS), help=f"comma-separated faults in order (default all: {', '.join(FAULTS)})")
    p.add_argument("--ci", action="store_true", help=f"the CI subset only ({', '.join(CI_SUBSET)})")
    p.add_argument("--profile", default="paper", help="the emulator's normal profile (default paper)")
    p.add_argument("--seed", type=int, default=0, help="emulator seed (default 0)")
    p.add_argument("--settle-s", type=float, default=4.0, help="normal operation before and after each fault [s] (default 4)")
    p.add_argument("--policy", choices=("delayed", "prescient"), default="delayed", help="robot policy (default delayed)")
    p.add_argument("--library", default=None, metavar="PATH", help="task library for --policy prescient")
    p.add_argument("--no-cameras", action="store_true",
                   help="run the robot without cameras (no video figures; lighter on a small machine)")
    p.add_argument("--playout-latency-ms", type=float, default=900.0,
                   help="the video playout latency L the operator imposes and announces (the robot's tau_b_hat) [ms] "
                   "(default 900: the paper profile's 750 ms backward delay + rendering, encoding and the hops)")
    p.add_argument("--operator-rest-s", type=float, default=5.0,
                   help="rest between the synthetic operator's motions [s] (default 5; must outlast the robot's 2 s "
                   "end-of-motion rule)")
    p.add_argument("--compensation-wait-s", type=float, default=20.0,
                   help="with --policy prescient, watch up to this long beyond SETTLE after a fault for compensation "
                   "to resume (ends earlier once it has, or 3 s after a recognition without it) [s] (default 20)")
    p.add_argument("--work-dir", default=None, metavar="DIR", help="process logs and statistics (default: beside --json)")
    add_floor_arguments(p, short_flag="--ci")
    a = p.parse_args(argv)
    try:
        faults = CI_SUBSET if a.ci else tuple(f for f in a.faults.split(",") if f)
        cfg = FaultCampaignConfig(faults=faults, profile=a.profile, seed=a.seed, settle_s=a.settle_s, policy=a.policy,
                                  library=a.library, cameras=not a.no_cameras, operator_rest_s=a.operator_rest_s,
                                  playout_latency_ms=a.playout_latency_ms,
                                  compensation_wait_s=a.compensation_wait_s)  # fmt: skip
        work = Path(a.work_dir) if a.work_dir else Path(a.json).with_suffix("")
        floor_cfg = floor_config_from_args(a, short=a.ci)
        with FloorRun(floor_cfg) as floor:
            fig = run_campaign(cfg, work, log=lambda s: print(s, file=sys.stderr))
    except PrescientError as e:
        print(f"teleop bench faults: {e}", file=sys.stderr)
        return 1
    fig.update(machine_floor=floor.figures, load_processes=floor_cfg.load_processes)
    Path(a.json).write_text(json.dumps(fig, indent=2, default=str) + "\n")
    print("\n".join(floor_lines(floor.figures)))
    summary = {k: fig[k] for k in ("crashes", "bad_commands_executed", "commands_sent", "commands_accepted", "commands_lost")}
    print(json.dumps(summary))
    for r in fig["faults"]:
        video = "" if "video" not in r else (f", video: late-dropped {100 * r['late_dropped_fraction']:.1f} %, lost "
                                             f"{r['frames_lost']}, {r['video_freezes']} freezes, longest {r['video_longest_freeze_s']:.2f} s")
        comp = "" if cfg.policy != "prescient" else f", compensating again {r['time_to_resume_compensation_s']} s"
        print(f"{r['fault']:>20}: stop decision {r['time_to_stop_decision_ms']} ms, safe stop {r['time_to_safe_stop_ms']} ms, "
              f"resume {r['time_to_resume_s']} s{comp}, longest telemetry gap {r['longest_freeze_s']:.2f} s, modes "
              f"{r['modes']}{video}")  # fmt: skip
    return 0 if fig["crashes"] == 0 and fig["bad_commands_executed"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
