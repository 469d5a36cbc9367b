"""The prescient reference policy: what the robot executes each 100 Hz tick (eq. 4 with blending and fallback).

Per tick, given the commands received since the last tick, the clock offset estimate theta (operator clock =
robot clock + theta) and the operator's announced playout latency L:

1. every received command goes into the :class:`~robot_station.command_history.CommandHistory` (invalid ones
   are rejected and counted, duplicates dropped; the robot keeps running on what it had);
2. accepted samples feed the :class:`~robot_station.motion_segmentation.MotionSegmenter` in operator-time
   order; at a motion's **onset** the predictor is reset to the back-dated onset and given every sample
   received since it; during the motion every accepted sample (late ones too, in time order) goes to the
   predictor, which recognises the task after enough of the motion has arrived; at the motion's **end** the
   prediction is reset;
3. before a sample is added, it is compared with what was predicted for its instant by earlier ticks
   (the divergence check of :mod:`robot_station.blending`);
4. :func:`~robot_station.compensation.compensation_timing` gives the operator instant to execute,
   t + theta + L, with tau_f and the horizon; the predictor is queried there;
5. the blend weight beta moves towards 1 (named strategy) when the prediction may be used, or ramps down to 0
   with a fallback reason; command = (1 - beta) delayed + beta predicted, with delayed = the newest command by
   sequence;
6. the :class:`~robot_station.rate_limiter.RateLimiter` bounds velocity and acceleration of the result.

The returned info dict (published every tick) holds: ``task``, ``speed`` (alpha), ``blend_weight``,
``tau_f_s``, ``tau_b_hat_s``, ``horizon_s``, ``fallback_reason`` (``""`` when compensating), and more
(``in_motion``, ``phase``, ``confidence``, ``novelty``, ``compensated``, ``t_target_operator_ns``,
``max_hand_speed_m_s``, ``max_hand_accel_m_s2``, ``prediction_std_m`` (the larger hand's posterior std at
the executed instant), counters).

Pure apart from the predictor's own computation: time comes in as ``now_ns``, nothing sleeps or reads a clock.
"""

from __future__ import annotations

import bisect
import concurrent.futures
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol, Sequence

import numpy as np

from robot_station.blending import BlendConfig, Blender, fallback_reason
from robot_station.command_history import CommandHistory
from robot_station.compensation import CompensationTiming, compensation_timing
from robot_station.motion_segmentation import MotionSegmenter, SegmentationConfig
from robot_station.policy import PolicyResult
from robot_station.prediction.config import OnlineConfig
from robot_station.prediction.online import OnlinePredictor, Prediction
from robot_station.prediction.recognition import Recognition, recognize
from robot_station.prediction.task_library import TaskLibrary
from robot_station.rate_limiter import RateLimiter, RateLimits, default_rate_limits
from shared.channels import CHANNEL_NAMES, LEFT_HAND, RIGHT_HAND, lower_bounds, upper_bounds
from shared.errors import ConfigError, PredictionError

__all__ = ["CommandLike", "PrescientPolicyConfig", "PolicyOutput", "PrescientPolicy"]


class CommandLike(Protocol):
    """What the policy needs of a received command (``robot_station.command_link.ReceivedCommand`` fits);
    read-only, so frozen dataclasses fit too."""

    @property
    def seq(self) -> int: ...

    @property
    def t_operator_ns(self) -> int: ...

    @property
    def values(self) -> np.ndarray: ...

    @property
    def t_arrival_ns(self) -> int: ...


@dataclass(frozen=True)
class PrescientPolicyConfig:
    """Everything the policy is tuned by.

    Attributes:
        dt_s: tick length [s] (100 Hz).
        segmentation: onset / end rule.
        blend: blending strategy and fallback rules.
        online: the predictor's per-tick settings (recognition timing, re-recognition). Recognition after
            0.3 s of received motion by default (the predictor's own default is 1 s): the onset rule fires about
            0.3 s after the backdated onset, so the robot recognises as soon as it knows a motion started; the
            calibrated confidence gate (``blend.min_confidence``) keeps unsure early recognitions out.
        limits: velocity / acceleration limits of the executed reference (default: :func:`default_rate_limits`).
        history_samples: most received samples kept (60 s at 100 Hz by default).
        prediction_log_s: how long the predictions issued for future instants are kept for the divergence
            check [s] (must exceed the round trip).
        recognition: ``"inline"`` runs the (re-)recognitions of eq. 8 inside :meth:`PrescientPolicy.step`
            (deterministic: the experiments' fast mode); ``"background"`` runs them in a worker thread on a
            snapshot of the motion and applies the result at a later tick, so a 100 Hz control loop does not
            stall for the 15 to 50 ms a recognition takes (the station's default).
    """

    dt_s: float = 0.01
    segmentation: SegmentationConfig = field(default_factory=SegmentationConfig)
    blend: BlendConfig = field(default_factory=BlendConfig)
    online: OnlineConfig = field(default_factory=lambda: OnlineConfig(recognize_after_s=0.3))
    limits: RateLimits = field(default_factory=default_rate_limits)
    history_samples: int = 6000
    prediction_log_s: float = 10.0
    recognition: Literal["inline", "background"] = "background"

    def __post_init__(self) -> None:
        if self.recognition not in ("inline", "background"):
            raise ConfigError(f"recognition must be 'inline' or 'background', got {self.recognition!r}")
        if not 0 < self.dt_s <= 1:
            raise ConfigError(f"dt_s must be in (0, 1] s, got {self.dt_s!r}")
        if tuple(self.limits.channels) != CHANNEL_NAMES:
            raise ConfigError("limits must cover the command channels in shared.channels.CHANNEL_NAMES order")
        if self.history_samples < 100:
            raise ConfigError(f"history_samples must be >= 100, got {self.history_samples!r}")
        if not self.prediction_log_s > 0:
            raise ConfigError(f"prediction_log_s must be > 0, got {self.prediction_log_s!r}")


#: one tick's decision: the same type as every policy's (values (N_CHANNELS,) or None before any valid command
#: arrived, the station then holding its posture; info: what the tick did, module docstring)
PolicyOutput = PolicyResult


class PrescientPolicy:
    """Delay-compensating reference policy (module docstring).

    Args:
        library: the trained task library; its channels must be the command channels.
        config: settings.
    """

    name = "prescient"

    def __init__(self, library: TaskLibrary, config: PrescientPolicyConfig = PrescientPolicyConfig()) -> None:
        if tuple(library.channels) != CHANNEL_NAMES:
            raise ConfigError(
                "the task library must be trained on the command channels in shared.channels.CHANNEL_NAMES order; "
                f"it has {list(library.channels)}"
            )
        self.library = library
        self.config = config
        self.history = CommandHistory(max_samples=config.history_samples)
        self.segmenter = MotionSegmenter(config.segmentation)
        background = config.recognition == "background"
        self.predictor = OnlinePredictor(library, config.online, auto_recognize=not background)
        self._executor = (
            concurrent.futures.ThreadPoolExecutor(max_workers=1, thread_name_prefix="recognition") if background else None
        )
        self._job: tuple[concurrent.futures.Future[Recognition], int] | None = None
        self._motion_id = 0
        self._next_recognition_s = config.online.recognize_after_s
        self.blender = Blender(config.blend)
        self.limiter = RateLimiter(config.limits, config.dt_s)
        ch = list(CHANNEL_NAMES)
        self._hand_idx = [np.array([ch.index(n) for n in h]) for h in (LEFT_HAND, RIGHT_HAND)]
        self._in_motion = False
        self._onset_ns: int | None = None
        self._pred_t: deque[int] = deque()  # operator instants predictions were issued for, increasing
        self._pred_v: deque[np.ndarray] = deque()  # the predicted hand positions (2, 3) for them
        self._rec_key: tuple[str, float] | None = None
        self._diverged = False
        self._n_divergent = 0
        #: the prediction queried at the last tick (N_CHANNELS,), None when there was none
        self.last_predicted: np.ndarray | None = None
        #: the predicted hand std at the last tick's horizon [m] (NaN when there was no prediction)
        self.last_hand_std_m = float("nan")
        self.counts: dict[str, int] = {"predictor_rejected": 0, "prediction_invalid": 0, "onsets": 0, "ends": 0}

    # ------------------------------------------------------------------------------------------ per tick
    def step(
        self,
        now_ns: int,
        received: Sequence[CommandLike],
        *,
        theta_ns: int | None,
        theta_converged: bool,
        playout_latency_ns: int | None,
    ) -> PolicyOutput:
        """One tick (module docstring).

        Args:
            now_ns: the tick's time, robot clock [ns].
            received: the commands received since the previous tick, in arrival order.
            theta_ns: clock offset estimate, operator clock - robot clock [ns] (None: none yet).
            theta_converged: the estimate may be used for compensation.
            playout_latency_ns: the operator's announced playout latency L = tau_b_hat [ns], None until known.
        """
        for cmd in received:
            self._receive(cmd)
        if self._executor is not None:
            self._schedule_recognition()
        newest = self.history.newest
        if newest is None:
            return PolicyOutput(None, self._info(None, None, 0.0, "no_command"))
        delayed = newest.values
        timing = compensation_timing(
            now_ns, newest.t_operator_ns, theta_ns=theta_ns, theta_converged=theta_converged,
            playout_latency_ns=playout_latency_ns,
        )
        pred: Prediction | None = None
        if self._in_motion and self.predictor.n_samples:
            pred = self.predictor.predict(timing.t_target_operator_ns * 1e-9)
        recognized = pred is not None and pred.is_recognized
        reason = self._fallback(pred, timing, recognized)
        predicted = delayed
        if recognized and pred is not None:
            predicted = pred.values
            if not self._plausible(predicted):
                self.counts["prediction_invalid"] += 1
                reason = reason or "invalid_prediction"
                predicted = delayed
        hand_std_m = self._hand_std(pred) if recognized else float("nan")
        beta = self.blender.step(now_ns, engage=reason == "", phase=None if pred is None else pred.phase, std_m=hand_std_m)
        if beta > 0.0 and predicted is delayed:
            # falling back while the prediction is unusable: blend from the last executed reference instead of
            # jumping (the limiter would bound the jump anyway; this keeps the fallback a ramp)
            last = self.limiter.position
            predicted = delayed if last is None else last
        blended = (1.0 - beta) * delayed + beta * predicted
        self.last_predicted = None if not recognized or pred is None else pred.values.copy()
        self.last_hand_std_m = hand_std_m
        executed = self.limiter.step(blended)
        if recognized and timing.compensated and pred is not None and reason != "invalid_prediction":
            self._log_prediction(timing.t_target_operator_ns, pred.values)
        return PolicyOutput(executed, self._info(timing, pred, beta, reason))

    # -------------------------------------------------------------------------------------- internals
    def _receive(self, cmd: CommandLike) -> None:
        outcome = self.history.add(cmd.seq, cmd.t_operator_ns, cmd.values, cmd.t_arrival_ns)
        if outcome not in ("newest", "late"):
            return
        t_ns = int(cmd.t_operator_ns)
        v = np.asarray(cmd.values, dtype=np.float64)
        self._check_divergence(t_ns, v)
        for ev in self.segmenter.update(t_ns, v):
            if ev.kind == "onset":
                self._start_motion(ev.t_event_ns)
                return  # this sample was fed with the window
            self._end_motion()
        if self._in_motion and self._onset_ns is not None and t_ns >= self._onset_ns:
            self._add_to_predictor(t_ns, v)

    def _schedule_recognition(self) -> None:
        """Background recognition: apply a finished job of the current motion, then submit the next one when
        the schedule of :class:`~robot_station.prediction.config.OnlineConfig` asks for it."""
        assert self._executor is not None
        if self._job is not None:
            fut, motion_id = self._job
            if not fut.done():
                return
            self._job = None
            try:
                rec = fut.result()
            except Exception:  # a failed recognition leaves the robot on the delayed command
                self.counts["recognition_failed"] = self.counts.get("recognition_failed", 0) + 1
                rec = None
            if rec is not None and motion_id == self._motion_id and self._in_motion:
                old = self.predictor.recognition
                # same task and speed: keep the incrementally conditioned posterior (and its recognition)
                if old is None or (old.task, old.alpha) != (rec.task, rec.alpha):
                    self.predictor.set_recognition(rec)  # rebuilds the posterior on every sample since the onset
                self._recognition_changed()
        if not self._in_motion or self._onset_ns is None:
            return
        t_latest_ns = self.history.latest_time_ns  # checked first: the window below copies the whole motion
        if t_latest_ns is None or (t_latest_ns - self._onset_ns) * 1e-9 < self._next_recognition_s:
            return
        t, v = self.history.window(self._onset_ns, None)
        if t.shape[0] < 2:
            return
        t_rel = (t - self._onset_ns) * 1e-9
        every = self.config.online.rerecognize_every_s
        self._next_recognition_s = float(t_rel[-1]) + (every if every > 0 else float("inf"))
        lib = self.library
        fut = self._executor.submit(recognize, lib.tasks, lib.channel_scale, lib.config, lib.calibration, t_rel, v)
        self._job = (fut, self._motion_id)

    def close(self) -> None:
        """Stop the background recognition thread (if any)."""
        if self._executor is not None:
            self._executor.shutdown(wait=False, cancel_futures=True)

    def _start_motion(self, t_onset_ns: int) -> None:
        self.counts["onsets"] += 1
        self._motion_id += 1
        self._next_recognition_s = self.config.online.recognize_after_s
        self._in_motion = True
        self._onset_ns = t_onset_ns
        self.predictor.reset(t_onset_ns * 1e-9)
        self._reset_prediction_state()
        t, v = self.history.window(t_onset_ns, None)
        for ti, vi in zip(t, v):
            self._add_to_predictor(int(ti), vi)

    def _end_motion(self) -> None:
        self.counts["ends"] += 1
        self._motion_id += 1
        self._in_motion = False
        self._onset_ns = None
        self.predictor.reset()
        self._reset_prediction_state()

    def _reset_prediction_state(self) -> None:
        self._pred_t.clear()
        self._pred_v.clear()
        self._rec_key = None
        self._diverged = False
        self._n_divergent = 0

    def _add_to_predictor(self, t_ns: int, v: np.ndarray) -> None:
        try:
            self.predictor.add_sample(t_ns * 1e-9, v)
        except PredictionError:
            self.counts["predictor_rejected"] += 1
        self._recognition_changed()

    def _recognition_changed(self) -> None:
        rec = self.predictor.recognition
        key = None if rec is None else (rec.task, float(rec.alpha))
        if key != self._rec_key:
            # a new task or speed: earlier predictions and their divergence no longer describe this model
            self._rec_key = key
            self._pred_t.clear()
            self._pred_v.clear()
            self._diverged = False
            self._n_divergent = 0

    def _log_prediction(self, t_target_ns: int, values: np.ndarray) -> None:
        if self._pred_t and t_target_ns <= self._pred_t[-1]:
            return  # keep the instants increasing (theta may step back)
        self._pred_t.append(int(t_target_ns))
        self._pred_v.append(np.stack([values[i] for i in self._hand_idx]))
        horizon = int(self.config.prediction_log_s * 1e9)
        while self._pred_t and self._pred_t[0] < t_target_ns - horizon:
            self._pred_t.popleft()
            self._pred_v.popleft()

    def _check_divergence(self, t_ns: int, v: np.ndarray) -> None:
        if not self._pred_t or t_ns < self._pred_t[0] or t_ns > self._pred_t[-1]:
            return
        i = bisect.bisect_left(self._pred_t, t_ns)
        if self._pred_t[i] == t_ns or i == 0:
            p = self._pred_v[i]
        else:
            t0, t1 = self._pred_t[i - 1], self._pred_t[i]
            w = (t_ns - t0) / (t1 - t0)
            p = (1.0 - w) * self._pred_v[i - 1] + w * self._pred_v[i]
        hands = np.stack([v[idx] for idx in self._hand_idx])
        d = float(np.max(np.linalg.norm(hands - p, axis=1)))
        if d > self.config.blend.divergence_m:
            self._n_divergent += 1
            if self._n_divergent >= self.config.blend.divergence_min_count:
                self._diverged = True
        else:
            self._n_divergent = 0

    def _fallback(self, pred: Prediction | None, timing: CompensationTiming, recognized: bool) -> str:
        if not self._in_motion:
            return "rest"
        return fallback_reason(
            self.config.blend,
            recognized=recognized,
            compensated=timing.compensated,
            confidence=0.0 if pred is None else float(pred.confidence),
            novelty=float("nan") if pred is None else float(pred.novelty),
            diverged=self._diverged,
        )

    def _hand_std(self, pred: Prediction | None) -> float:
        """The larger of the two hands' posterior std at the queried instant, norm over x, y, z [m]."""
        if pred is None:
            return float("nan")
        s = max(float(np.linalg.norm(pred.std[i])) for i in self._hand_idx)
        return s if np.isfinite(s) else float("nan")

    @staticmethod
    def _plausible(values: np.ndarray) -> bool:
        return bool(np.all(np.isfinite(values)) and np.all(values >= lower_bounds()) and np.all(values <= upper_bounds()))

    def _info(self, timing: CompensationTiming | None, pred: Prediction | None, beta: float, reason: str) -> dict[str, Any]:
        rec = pred is not None and pred.is_recognized
        return {
            "task": pred.task if rec and pred is not None else None,
            "speed": float(pred.alpha) if rec and pred is not None else None,
            "blend_weight": float(beta),
            "tau_f_s": None if timing is None else timing.tau_f_s,
            "tau_b_hat_s": None if timing is None else timing.tau_b_hat_s,
            "horizon_s": 0.0 if timing is None else timing.horizon_s,
            "fallback_reason": reason,
            "compensated": bool(timing is not None and timing.compensated),
            "uncompensated_reason": "" if timing is None else timing.reason,
            "t_target_operator_ns": None if timing is None else int(timing.t_target_operator_ns),
            "in_motion": self._in_motion,
            "phase": float(pred.phase) if rec and pred is not None else None,
            "confidence": float(pred.confidence) if rec and pred is not None else None,
            "novelty": float(pred.novelty) if rec and pred is not None else None,
            "prediction_std_m": float(self.last_hand_std_m) if rec and np.isfinite(self.last_hand_std_m) else None,
            "max_hand_speed_m_s": self.limiter.max_hand_speed_m_s,
            "max_hand_accel_m_s2": self.limiter.max_hand_accel_m_s2,
            "n_invalid": self.history.counts["invalid"],
            "n_duplicate": self.history.counts["duplicate"],
            "n_late": self.history.counts["late"],
        }
