"""A human-like operator: one trial of a task as a whole-body motion in human space, seeded.

Every human feature has a parameter in :class:`OperatorConfig` and a source or rationale:

* **Bell-shaped speed** between via points: each movement is a minimum-jerk submovement (Flash & Hogan 1985).
* **Overlapping submovements**: without a hold, the next movement starts before the previous one ends
  (``overlap_max``), as in natural sequences (Flash & Henis 1991).
* **Overall speed** varies from trial to trial by a factor ``speed_factor`` (durations divided by it); the
  dataset presets draw it in ``speed_range`` ([0.87, 1.13] in 2.0.0, [0.75, 1.25] in 1.0.0).
* **Timing scatter** of each phase (log-normal, ``duration_sd_log``, ``hold_sd_log``), since a person never
  repeats the same rhythm.
* **Per-trial style** (generator 2.0.0, ``model="2.0.0"``, the default; see docs/operator_model.md for the
  comparison with real recordings that asked for it): a persistent tempo (``tempo_sd_log``) times a slowly
  varying rate (an Ornstein-Uhlenbeck log rate in time, ``rate_sd_log``, ``rate_tau_s``) shared by every
  movement, hold, hesitation and correction of the trial; a shared curvature (``style_curvature_sd``), end-point
  bias (``style_bias_sd_m``; not on where an aimed movement lands), rest pose (``style_rest_sd_m``) and trunk posture (``posture_phase_share`` of the
  posture scatter stays per phase); movement durations growing with amplitude (``amplitude_exponent``). A slow
  or wide start predicts a slow or wide finish, as in real repeated motion. 1.0.0 (``operator_config("1.0.0")``)
  draws all of this per phase, as before, bit for bit.
* **Goal scatter**: object placement scatter (in :mod:`.tasks`) plus a human end-point scatter
  ``endpoint_sd_m`` per axis (end-point variability of reaching, van Beers, Haggard & Wolpert 2004: about 1 cm).
* **Curved paths**: a mid-course deviation of ``curvature_mean`` +- ``curvature_sd`` of the amplitude, upward
  and sideways (hand paths are slightly curved, Atkeson & Hollerbach 1985).
* **Strategy**: chosen by the task builder (back / legs / mixed for low boxes; approach styles for obstacles).
* **Hesitations**: with probability ``hesitation_prob`` a movement stops part-way for ``hesitation_pause_s``.
* **Corrections**: with probability ``correction_prob`` a precision movement lands off target by
  ``correction_error_frac`` of its amplitude and a corrective submovement follows (Meyer et al. 1988).
* **Posture** lags or leads the hands (``posture_lag_sd_s``) and scatters (``posture_sd_rad``, ``drop_sd_m``);
  the person leans further when a target is out of comfortable reach.
* **Gaze**: the head turns to the next target ``gaze_lead_s`` before the hand (eye-hand coordination,
  Johansson et al. 2001), covering ``gaze_head_share`` of the gaze angle (the eyes do the rest).
* **Tremor**: physiological tremor, 8-12 Hz, ``tremor_rms_m`` at the hand (Elble & Koller 1990).
* **Sensor noise**: white noise ``sensor_noise_m`` / ``joint_noise_rad`` and slow drift ``sensor_drift_m``
  (2.0.0: 0.15 mm white and a drift smoothed once more, for a resting-speed floor below 1 % of the peak speed)
  (inertial motion-capture suits such as Xsens MVN: millimetres of noise, drifting positions),
  postural sway ``sway_m`` of the pelvis.

All randomness comes from the ``numpy.random.Generator`` passed in; no clock, no I/O.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.signal import lfilter

from operator_station.human_body import HumanBody, trunk_rotation
from shared.min_jerk import Submovement, superpose
from operator_station.humans.tasks import REST, REST_OFFSET_FROM_SHOULDER_M, Phase, Posture, TaskPlan
from operator_station.retargeting import HUMAN_CHANNELS, HUMAN_JOINTS, Retargeting
from shared.channels import channel
from shared.errors import ConfigError
from shared.trajectory import Trajectory

__all__ = ["MODELS", "OperatorConfig", "generate_motion", "operator_config"]

#: versions of the operator model (the dataset generator's ``generator_version``), oldest first
MODELS: tuple[str, ...] = ("1.0.0", "2.0.0")


def _check_range(name: str, r: tuple[float, float], lo: float, hi: float) -> None:
    if not (lo <= r[0] <= r[1] <= hi):
        raise ConfigError(f"OperatorConfig.{name} = {r!r} must satisfy {lo} <= low <= high <= {hi}")


@dataclass(frozen=True)
class OperatorConfig:
    """Variability of the human operator (see the module docstring for sources). Seconds, metres, radians."""

    model: str = "2.0.0"
    rate_hz: float = 100.0
    speed_range: tuple[float, float] = (0.87, 1.13)
    duration_sd_log: float = 0.09
    hold_sd_log: float = 0.05
    overlap_min: float = 0.08
    overlap_max: float = 0.20
    endpoint_sd_m: float = 0.004
    curvature_mean: float = 0.06
    curvature_sd: float = 0.015
    hesitation_prob: float = 0.2
    hesitation_pause_s: tuple[float, float] = (0.02, 0.12)
    correction_prob: float = 0.3
    correction_error_frac: float = 0.06
    correction_s: tuple[float, float] = (0.2, 0.35)
    posture_sd_rad: float = 0.05
    drop_sd_m: float = 0.02
    posture_lag_sd_s: float = 0.10
    gaze_lead_s: tuple[float, float] = (0.10, 0.35)
    gaze_head_share: float = 0.7
    tremor_rms_m: float = 0.0004
    tremor_hz: tuple[float, float] = (8.0, 12.0)
    sensor_noise_m: float = 0.00015
    sensor_drift_m: float = 0.0020
    tempo_sd_log: float = 0.03
    rate_sd_log: float = 0.08
    rate_tau_s: float = 0.8
    style_curvature_sd: float = 0.04
    style_bias_sd_m: float = 0.02
    style_rest_sd_m: float = 0.02
    amplitude_exponent: float = 0.55
    amplitude_ref_m: float = 0.3
    posture_phase_share: float = 0.4
    joint_noise_rad: float = 0.005
    sway_m: float = 0.003
    rest_start_s: tuple[float, float] = (0.6, 1.2)
    rest_end_s: tuple[float, float] = (1.0, 1.8)
    comfortable_reach_m: float = 0.26
    body: HumanBody = field(default_factory=HumanBody)

    def __post_init__(self) -> None:
        if self.model not in MODELS:
            raise ConfigError(f"OperatorConfig.model = {self.model!r}; valid generator versions: {', '.join(MODELS)}")
        if not (10.0 <= self.rate_hz <= 1000.0):
            raise ConfigError(f"OperatorConfig.rate_hz = {self.rate_hz!r} outside [10, 1000] Hz")
        _check_range("speed_range", self.speed_range, 0.2, 5.0)
        _check_range("hesitation_pause_s", self.hesitation_pause_s, 0.0, 5.0)
        _check_range("gaze_lead_s", self.gaze_lead_s, 0.0, 2.0)
        _check_range("correction_s", self.correction_s, 0.05, 2.0)
        _check_range("tremor_hz", self.tremor_hz, 1.0, 40.0)
        _check_range("rest_start_s", self.rest_start_s, 0.0, 10.0)
        _check_range("rest_end_s", self.rest_end_s, 0.0, 10.0)
        if not (0.0 <= self.overlap_min <= self.overlap_max):
            raise ConfigError(f"OperatorConfig.overlap_min = {self.overlap_min!r} must lie in [0, overlap_max]")
        for name in ("hesitation_prob", "correction_prob", "overlap_max", "gaze_head_share"):
            v = getattr(self, name)
            if not (0.0 <= v <= 1.0):
                raise ConfigError(f"OperatorConfig.{name} = {v!r} outside [0, 1]")
        for name in ("duration_sd_log", "hold_sd_log", "endpoint_sd_m", "curvature_sd", "correction_error_frac",
                     "posture_sd_rad", "drop_sd_m", "posture_lag_sd_s", "tremor_rms_m", "sensor_noise_m",
                     "sensor_drift_m", "joint_noise_rad", "sway_m", "tempo_sd_log", "rate_sd_log", "style_curvature_sd",
                     "style_bias_sd_m", "style_rest_sd_m", "amplitude_exponent", "posture_phase_share"):
            v = getattr(self, name)
            if not (v >= 0.0 and np.isfinite(v)):
                raise ConfigError(f"OperatorConfig.{name} = {v!r} must be finite and >= 0")
        if not (0.05 <= self.rate_tau_s <= 100.0) or not (0.01 <= self.amplitude_ref_m <= 2.0):
            raise ConfigError(f"OperatorConfig.rate_tau_s = {self.rate_tau_s!r} must lie in [0.05, 100] s and "
                              f"amplitude_ref_m = {self.amplitude_ref_m!r} in [0.01, 2] m")  # fmt: skip
        if not (0.05 <= self.comfortable_reach_m <= 1.0):
            raise ConfigError(f"OperatorConfig.comfortable_reach_m = {self.comfortable_reach_m!r} outside [0.05, 1] m")


def operator_config(version: str) -> OperatorConfig:
    """The operator of generator ``version``: "1.0.0" (every draw per phase, +-25 % speed, 1 mm sensor noise;
    kept so that earlier figures can be reproduced bit for bit) or "2.0.0" (the default: a per-trial style)."""
    if version == "1.0.0":
        return OperatorConfig(model="1.0.0", speed_range=(0.75, 1.25), duration_sd_log=0.12, hold_sd_log=0.30,
                              overlap_max=0.20, endpoint_sd_m=0.010, curvature_sd=0.04, sensor_noise_m=0.0010,
                              hesitation_prob=0.15, hesitation_pause_s=(0.15, 0.45), correction_prob=0.35,
                              correction_s=(0.25, 0.4))  # fmt: skip
    if version == "2.0.0":
        return OperatorConfig()
    raise ConfigError(f"unknown generator version {version!r}; valid: {', '.join(MODELS)}")


@dataclass(frozen=True)
class _Style:
    """What a person keeps through one trial (generator 2.0.0): tempo, path curvature, end-point bias, rest."""

    curvature_up: float
    curvature_lat: float
    bias_m: np.ndarray
    rest_offset_m: np.ndarray
    posture_offset: np.ndarray


def _lowpass_noise(rng: np.random.Generator, n: int, dims: int, sd: float, tau_s: float, rate_hz: float) -> np.ndarray:
    """First-order low-pass Gaussian noise (n, dims) with stationary sd ``sd`` and time constant ``tau_s``."""
    a = float(np.exp(-1.0 / (tau_s * rate_hz)))
    e = rng.normal(0.0, sd * np.sqrt(1.0 - a * a), (n, dims))
    x0 = rng.normal(0.0, sd, (1, dims))
    y, _ = lfilter([1.0], [1.0, -a], e, axis=0, zi=a * x0)
    return y


def _smooth_drift(drift: np.ndarray, rate_hz: float, tau_s: float = 0.5) -> np.ndarray:
    """Generator 2.0.0: the drift once more low-passed (time constant ``tau_s``, started at its first value),
    so that it wanders smoothly instead of stepping at every sample (a suit's drift has no velocity noise),
    rescaled to its sd before."""
    a = float(np.exp(-1.0 / (tau_s * rate_hz)))
    y, _ = lfilter([1.0 - a], [1.0, -a], drift, axis=0, zi=a * drift[:1])
    sd_in, sd_out = float(np.std(drift)), float(np.std(y))
    return y * (sd_in / sd_out) if sd_out > 0.0 else y


def _tremor(rng: np.random.Generator, n: int, rms: float, f_hz: float, rate_hz: float) -> np.ndarray:
    """Narrow-band (resonator at ``f_hz``) Gaussian noise (n, 3) with RMS ``rms`` per axis [m]."""
    if rms == 0.0:
        return np.zeros((n, 3))
    r, w = 0.97, 2.0 * np.pi * f_hz / rate_hz
    burn = 200
    e = rng.normal(0.0, 1.0, (n + burn, 3))
    y = lfilter([1.0], [1.0, -2.0 * r * np.cos(w), r * r], e, axis=0)[burn:]
    return y * (rms / max(float(np.std(y)), 1e-12))


class _Builder:
    """Turns a TaskPlan into submovement tracks (all state of one trial)."""

    def __init__(self, plan: TaskPlan, rng: np.random.Generator, speed: float, cfg: OperatorConfig, rt: Retargeting):
        self.plan, self.rng, self.speed, self.cfg, self.rt = plan, rng, speed, cfg, rt
        self.body = cfg.body
        self.style: _Style | None = None
        self.log_rate = 0.0
        self.tempo_log = 0.0
        self.wander_log = 0.0
        self.wander_t_s = 0.0

    def _draw_style(self) -> None:
        """Generator 2.0.0: the trial's style, drawn before anything else of the trial."""
        c, rng = self.cfg, self.rng
        self.style = _Style(
            curvature_up=float(rng.normal(0.0, c.style_curvature_sd)),
            curvature_lat=float(rng.normal(0.0, c.style_curvature_sd)),
            bias_m=rng.normal(0.0, c.style_bias_sd_m, 3),
            rest_offset_m=rng.normal(0.0, c.style_rest_sd_m, 3),
            posture_offset=rng.normal(0.0, 1.0, 4) * self._posture_sd(),
        )
        self.tempo_log = float(rng.normal(0.0, c.tempo_sd_log))
        self.wander_log = float(rng.normal(0.0, c.rate_sd_log))
        self.log_rate = self.tempo_log + self.wander_log

    def _timing(self, ph: Phase, goals_h: dict, hands_h: dict, t0_s: float) -> tuple[float, float]:
        """Generator 2.0.0: (movement, hold) durations [s] of ``ph`` starting at ``t0_s``: the trial's tempo
        (persistent) times a slowly wandering rate (an Ornstein-Uhlenbeck log rate in time, sd
        ``rate_sd_log``, time constant ``rate_tau_s``), a small per-phase scatter, and a movement duration
        growing with its amplitude (``(amplitude / amplitude_ref_m) ** amplitude_exponent``)."""
        c, rng = self.cfg, self.rng
        rho = float(np.exp(-max(t0_s - self.wander_t_s, 0.0) / c.rate_tau_s))
        self.wander_log = rho * self.wander_log + float(np.sqrt(1.0 - rho * rho)) * float(rng.normal(0.0, c.rate_sd_log))
        self.wander_t_s = t0_s
        self.log_rate = self.tempo_log + self.wander_log
        amp = max([float(np.linalg.norm(p - hands_h[s])) for s, p in goals_h.items()], default=0.0)
        grow = float(np.clip((amp / c.amplitude_ref_m) ** c.amplitude_exponent, 0.6, 1.6)) if amp > 1e-3 else 1.0
        tempo = float(np.exp(self.log_rate)) / self.speed
        D = ph.duration_s * grow * tempo * float(np.exp(rng.normal(0.0, c.duration_sd_log)))
        hold = ph.hold_s * tempo * float(np.exp(rng.normal(0.0, c.hold_sd_log))) if ph.hold_s > 0 else 0.0
        return D, hold

    # ---- geometry helpers ----
    def _posture_sd(self) -> np.ndarray:
        """Posture scatter sd of (pitch, yaw, roll) [rad] and drop [m]."""
        c = self.cfg
        return np.array([c.posture_sd_rad, 0.5 * c.posture_sd_rad, 0.3 * c.posture_sd_rad, c.drop_sd_m])

    def _posture_vec(self, p: Posture, scatter: bool) -> np.ndarray:
        v = np.array([p.torso_pitch, p.torso_yaw, p.torso_roll, p.drop_m], dtype=np.float64)
        if scatter and self.style is None:
            v += self.rng.normal(0.0, 1.0, 4) * self._posture_sd()
        elif scatter and self.style is not None:
            # 2.0.0: the trial's own posture (how far this person bends today) and a smaller per-phase part
            share = self.cfg.posture_phase_share
            v += self.style.posture_offset * np.sqrt(1.0 - share**2) + share * self.rng.normal(0.0, 1.0, 4) * self._posture_sd()
        v[3] = max(v[3], 0.0)
        return v

    def _robot_shoulders(self, post: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        q = np.zeros(len(HUMAN_JOINTS))
        idx = {j: i for i, j in enumerate(HUMAN_JOINTS)}
        q[idx["torso_pitch"]], q[idx["torso_yaw"]], q[idx["torso_roll"]] = post[0], post[1], post[2]
        q = self.rt.robot_joints(q)
        pelvis = self.body.pelvis(post[3], post[0])
        w = float(np.clip(self.rt.robot_waist(pelvis[2]), *self.rt.config.robot_waist_range_m))
        return self.rt.robot_shoulders(w, q[idx["torso_pitch"]], q[idx["torso_yaw"]], q[idx["torso_roll"]])

    def _robot_target(self, target, side: str, post: np.ndarray) -> np.ndarray:
        if isinstance(target, str):
            if target != REST:
                raise ConfigError(f"unknown hand target {target!r}")
            ls, rs = self._robot_shoulders(post)
            ox, oy, oz = REST_OFFSET_FROM_SHOULDER_M
            if self.style is not None:
                ox, oy, oz = np.array([ox, oy, oz]) + self.style.rest_offset_m
            return ls + np.array([ox, oy, oz]) if side == "l" else rs + np.array([ox, -oy, oz])
        return np.asarray(target, dtype=np.float64)

    def _to_human(self, robot_p: np.ndarray, side: str, post: np.ndarray) -> np.ndarray:
        pelvis = self.body.pelvis(post[3], post[0])
        return self.rt.human_hand_for(robot_p, side, pelvis, float(post[0]), float(post[1]), float(post[2]))

    def _lean_for_reach(self, post: np.ndarray, targets: list[tuple[str, np.ndarray]]) -> np.ndarray:
        """Lean forward (up to 1.1 rad) until every fixed hand target is within comfortable reach."""
        post = post.copy()
        for _ in range(60):
            ls, rs = self._robot_shoulders(post)
            far = [np.linalg.norm(p - (ls if s == "l" else rs)) for s, p in targets]
            if not far or max(far) <= self.cfg.comfortable_reach_m or post[0] >= 1.1:
                break
            post[0] += 0.02
        return post

    def _neck(self, post: np.ndarray, gaze_robot: np.ndarray) -> np.ndarray:
        """Neck (pitch, yaw) [rad] that turns the robot's head toward ``gaze_robot`` by the head's share."""
        pelvis = self.body.pelvis(post[3], post[0])
        w = float(np.clip(self.rt.robot_waist(pelvis[2]), *self.rt.config.robot_waist_range_m))
        R = trunk_rotation(post[0], post[1], post[2])
        eye = np.array([0.0, 0.0, w]) + R @ np.array([0.03, 0.0, 0.25])
        d = gaze_robot - eye
        down = float(np.arctan2(-d[2], np.hypot(d[0], d[1])))
        # an object right below the eyes has no defined direction: turn the head only for what lies ahead
        left = float(np.arctan2(d[1], max(d[0], 0.10)))
        share = self.cfg.gaze_head_share
        return np.array([post[0] - share * down, share * left + post[1]])

    def _dur(self, nominal: float, sd_log: float) -> float:
        return float(nominal / self.speed * np.exp(self.rng.normal(0.0, sd_log))) if nominal > 0 else 0.0

    def _bump(self, delta: np.ndarray) -> np.ndarray:
        amp = float(np.linalg.norm(delta))
        if amp < 1e-6:
            return np.zeros(3)
        d = delta / amp
        up = np.array([0.0, 0.0, 1.0])
        n_up = up - d * float(d @ up)
        n_lat = np.cross(d, up)
        out = np.zeros(3)
        st = self.style
        up0, lat0 = (0.0, 0.0) if st is None else (st.curvature_up, st.curvature_lat)
        if np.linalg.norm(n_up) > 1e-3:
            k = self.rng.normal(self.cfg.curvature_mean, self.cfg.curvature_sd) + up0
            out += k * amp * n_up / np.linalg.norm(n_up)
        if np.linalg.norm(n_lat) > 1e-3:
            out += (self.rng.normal(0.0, self.cfg.curvature_sd) + lat0) * amp * n_lat / np.linalg.norm(n_lat)
        return out

    # ---- the plan ----
    def build(self) -> dict:
        cfg, rng, plan = self.cfg, self.rng, self.plan
        if cfg.model != "1.0.0":
            self._draw_style()
        post = self._posture_vec(plan.start_posture, scatter=True)
        hands_r = {s: self._robot_target(t, s, post) for s, t in (("l", plan.start_l), ("r", plan.start_r))}
        post = self._lean_for_reach(post, [(s, p) for s, p in hands_r.items() if not isinstance((plan.start_l if s == "l" else plan.start_r), str)])
        hands_h = {s: self._to_human(hands_r[s], s, post) for s in ("l", "r")}
        prosup = np.asarray(plan.start_prosup, dtype=np.float64)
        gaze0 = 0.5 * (hands_r["l"] + hands_r["r"]) + np.array([0.3, 0.0, 0.1])
        neck = self._neck(post, gaze0)
        start = {"posture": post.copy(), "l": hands_h["l"].copy(), "r": hands_h["r"].copy(), "prosup": prosup.copy(), "neck": neck.copy()}
        moves: dict[str, list[Submovement]] = {k: [] for k in start}
        events: list[dict] = []
        t = float(rng.uniform(*cfg.rest_start_s))
        motion_start = t
        end = t
        motion_end = t
        for ph in plan.phases:
            if self.style is None:
                D = self._dur(ph.duration_s, cfg.duration_sd_log)
                hold = self._dur(ph.hold_s, cfg.hold_sd_log)
            t0 = t
            # posture first: hand targets are reached in the posture of this phase
            new_post = post if ph.posture is None else self._posture_vec(ph.posture, scatter=True)
            targets_r = {}
            for s, tgt in (("l", ph.l_hand), ("r", ph.r_hand)):
                if tgt is not None:
                    targets_r[s] = self._robot_target(tgt, s, new_post)
            fixed = [(s, p) for s, p in targets_r.items() if not isinstance(ph.l_hand if s == "l" else ph.r_hand, str)]
            new_post = self._lean_for_reach(new_post, fixed)
            goals_h = None
            if self.style is not None:
                # 2.0.0: the hand goals first, so that the movement's duration can grow with its amplitude
                goals_h = {s: self._to_human(p_r, s, new_post) + rng.normal(0.0, cfg.endpoint_sd_m, 3) + self.style.bias_m
                           for s, p_r in targets_r.items()}  # fmt: skip
                D, hold = self._timing(ph, goals_h, hands_h, t0)
                if ph.aimed:
                    # the bias shifts where the hands travel, not where an aimed movement lands: the operator aims
                    # at what the robot's camera shows at contact (the duration was planned for the biased path)
                    goals_h = {s: g - self.style.bias_m for s, g in goals_h.items()}
            # hesitations and corrections take the trial's tempo (2.0.0); 1.0.0 kept them fixed
            tempo = 1.0 if self.style is None else float(np.exp(self.log_rate)) / self.speed
            if ph.posture is not None or fixed:
                lag = float(rng.normal(0.0, cfg.posture_lag_sd_s))
                moves["posture"].append(
                    Submovement(max(t0 + lag, 0.0), D * float(rng.uniform(0.9, 1.2)), new_post - post)
                )
            # hesitation: the hands stop part-way for a moment
            pause = 0.0
            split = None
            if targets_r and rng.random() < cfg.hesitation_prob:
                pause = float(rng.uniform(*cfg.hesitation_pause_s)) * tempo
                split = float(rng.uniform(0.4, 0.7))
            corrected = ph.aimed and rng.random() < cfg.correction_prob
            t_corr = t0 + D * float(rng.uniform(0.75, 0.9)) + pause
            d_corr = float(rng.uniform(*cfg.correction_s)) / self.speed * (1.0 if self.style is None else float(np.exp(self.log_rate)))
            corr_err = None
            for s, p_r in targets_r.items():
                if goals_h is None:
                    goal_h = self._to_human(p_r, s, new_post) + rng.normal(0.0, cfg.endpoint_sd_m, 3)
                else:
                    goal_h = goals_h[s]
                delta = goal_h - hands_h[s]
                if corrected:
                    if corr_err is None:
                        corr_err = rng.normal(0.0, 1.0, 3)
                    err = corr_err * (cfg.correction_error_frac * float(np.linalg.norm(delta)) + 0.005)
                else:
                    err = np.zeros(3)
                via = ph.via_l if s == "l" else ph.via_r
                if via is not None:
                    v_h = self._to_human(np.asarray(via, dtype=np.float64), s, new_post)
                    moves[s].append(Submovement(t0, 0.55 * D, v_h - hands_h[s]))
                    moves[s].append(Submovement(t0 + 0.40 * D + pause, 0.60 * D, goal_h + err - v_h))
                elif split is not None:
                    moves[s].append(Submovement(t0, 0.6 * D, split * delta, self._bump(split * delta)))
                    moves[s].append(
                        Submovement(t0 + 0.6 * D + pause, 0.6 * D, (1 - split) * delta + err, self._bump((1 - split) * delta))
                    )
                else:
                    moves[s].append(Submovement(t0, D, delta + err, self._bump(delta)))
                if corrected:
                    moves[s].append(Submovement(t_corr, d_corr, -err))
                hands_h[s] = goal_h
                hands_r[s] = p_r
            if ph.prosup is not None:
                new_pro = np.asarray(ph.prosup, dtype=np.float64) + rng.normal(0.0, 0.05, 2)
                moves["prosup"].append(Submovement(t0, D, new_pro - prosup))
                prosup = new_pro
            # gaze leads the hands
            if ph.gaze is not None:
                g = np.asarray(ph.gaze, dtype=np.float64)
            elif targets_r:
                g = targets_r["r"] if "r" in targets_r else targets_r["l"]  # the moving hand's target
            else:
                g = None
            if g is not None:
                new_neck = self._neck(new_post, g + rng.normal(0.0, 0.01, 3))
                lead = float(rng.uniform(*cfg.gaze_lead_s))
                moves["neck"].append(Submovement(max(t0 - lead, 0.0), 0.7 * D, new_neck - neck))
                neck = new_neck
            post = new_post
            phase_end = t0 + D + pause + (d_corr if corrected else 0.0)
            events.append({"phase": ph.name, "t_start_s": t0, "t_end_s": phase_end, "hold_s": hold})
            overlap = float(rng.uniform(cfg.overlap_min if self.style else 0.0, cfg.overlap_max)) * D if ph.hold_s == 0.0 else 0.0
            if self.style is None:
                t = t0 + D + pause + hold - overlap
            else:
                # 2.0.0: the hold begins once the hand has landed, after its corrective submovement
                landed = max(t0 + D + pause, t_corr + d_corr) if corrected else t0 + D + pause
                t = landed + hold - overlap
            end = max(end, phase_end, t)
            motion_end = max(motion_end, phase_end)
        t_total = end + float(rng.uniform(*cfg.rest_end_s))
        return {"start": start, "moves": moves, "t_total": t_total, "events": events,
                "motion_start_s": motion_start, "motion_end_s": motion_end}


def _elbow_flexion(shoulder: np.ndarray, hand: np.ndarray, body: HumanBody) -> np.ndarray:
    """Elbow flexion [rad] (0 straight) from the shoulder-hand distance, law of cosines; shape (n,)."""
    a, b = body.upper_arm_m, body.forearm_m + body.hand_grip_m
    d = np.clip(np.linalg.norm(hand - shoulder, axis=-1), abs(a - b) + 1e-3, a + b - 1e-4)
    interior = np.arccos(np.clip((a * a + b * b - d * d) / (2 * a * b), -1.0, 1.0))
    return np.pi - interior


def _shoulder_rotation(shoulder: np.ndarray, hand: np.ndarray, side: str, body: HumanBody) -> np.ndarray:
    """Humeral rotation [rad] (> 0 inwards): grows as the hand moves toward the midline and in front (shape (n,)).

    A kinematic heuristic standing in for the arm's swivel: with the elbow bent, bringing the hand medially
    is done by internal rotation of the upper arm.
    """
    medial = (shoulder[:, 1] - hand[:, 1]) if side == "l" else (hand[:, 1] - shoulder[:, 1])
    forward = hand[:, 0] - shoulder[:, 0]
    L = body.arm_length_m
    return 0.15 + 1.1 * medial / L + 0.3 * forward / L


def generate_motion(
    plan: TaskPlan,
    rng: np.random.Generator,
    *,
    speed_factor: float,
    config: OperatorConfig | None = None,
    retargeting: Retargeting | None = None,
    name: str = "",
) -> Trajectory:
    """One trial of ``plan`` as a human-space motion.

    Args:
        plan: the task plan (from :func:`operator_station.humans.tasks.build_task`).
        rng: all randomness of the trial.
        speed_factor: overall speed (> 1 faster); every duration is divided by it [-].
        config: operator variability; defaults to :class:`OperatorConfig`.
        retargeting: the map used to turn the robot-scene goals into human hand positions (its
            ``config.human`` should be ``config.body``).
        name: trajectory name.

    Returns:
        A Trajectory with channels :data:`operator_station.retargeting.HUMAN_CHANNELS` (human frame, SI units),
        t_s = k / rate_hz from 0, task = ``plan.task``; meta holds ``space="human"``, ``speed_factor``,
        ``strategy``, ``goal_m``, the phase ``events`` (movement start/end times [s]) and ``motion_start_s`` /
        ``motion_end_s``: when the first movement starts and the last one ends (holds and rests excluded) [s].
    """
    cfg = config or OperatorConfig()
    rt = retargeting or Retargeting()
    if not (0.2 <= speed_factor <= 5.0):
        raise ConfigError(f"speed_factor = {speed_factor!r} outside [0.2, 5]")
    b = _Builder(plan, rng, float(speed_factor), cfg, rt)
    spec = b.build()
    n = int(round(spec["t_total"] * cfg.rate_hz)) + 1
    t = np.arange(n) / cfg.rate_hz
    st, mv = spec["start"], spec["moves"]
    post = superpose(t, st["posture"], mv["posture"])
    lh = superpose(t, st["l"], mv["l"])
    rh = superpose(t, st["r"], mv["r"])
    pro = superpose(t, st["prosup"], mv["prosup"])
    neck = superpose(t, st["neck"], mv["neck"])
    pitch, yaw, roll, drop = post[:, 0], post[:, 1], post[:, 2], np.maximum(post[:, 3], 0.0)
    body = cfg.body
    pelvis = body.pelvis(drop, pitch)
    pelvis[:, :2] += _lowpass_noise(rng, n, 2, cfg.sway_m, 1.0, cfg.rate_hz)
    pelvis[:, 2] += _lowpass_noise(rng, n, 1, 0.3 * cfg.sway_m, 1.0, cfg.rate_hz)[:, 0]
    f_tremor = rng.uniform(*cfg.tremor_hz, 2)
    lh = lh + _tremor(rng, n, cfg.tremor_rms_m, float(f_tremor[0]), cfg.rate_hz)
    rh = rh + _tremor(rng, n, cfg.tremor_rms_m, float(f_tremor[1]), cfg.rate_hz)
    ls, rs = body.shoulders(pelvis, pitch, yaw, roll)
    com = body.centre_of_mass(pelvis, pitch, yaw, roll, lh, rh)
    joints = {
        "l_shoulder_yaw": _shoulder_rotation(ls, lh, "l", body),
        "l_elbow": _elbow_flexion(ls, lh, body),
        "l_wrist_prosup": pro[:, 0],
        "r_shoulder_yaw": _shoulder_rotation(rs, rh, "r", body),
        "r_elbow": _elbow_flexion(rs, rh, body),
        "r_wrist_prosup": pro[:, 1],
        "neck_pitch": neck[:, 0],
        "neck_yaw": neck[:, 1],
        "torso_pitch": pitch,
        "torso_yaw": yaw,
        "torso_roll": roll,
    }
    # measurement: the suit's noise and drift on top of the motion
    def meas_pos(x: np.ndarray) -> np.ndarray:
        white = rng.normal(0.0, cfg.sensor_noise_m, x.shape)
        drift = _lowpass_noise(rng, x.shape[0], x.shape[1], cfg.sensor_drift_m, 3.0, cfg.rate_hz)
        if cfg.model != "1.0.0":
            drift = _smooth_drift(drift, cfg.rate_hz)
        return x + white + drift

    cols = {}
    for k, v in zip(("pelvis_x", "pelvis_y", "pelvis_z"), meas_pos(pelvis).T):
        cols[k] = v
    for k, v in zip(("com_x", "com_y", "com_z"), meas_pos(com).T):
        cols[k] = v
    for k, v in zip(("l_hand_x", "l_hand_y", "l_hand_z"), meas_pos(lh).T):
        cols[k] = v
    for k, v in zip(("r_hand_x", "r_hand_y", "r_hand_z"), meas_pos(rh).T):
        cols[k] = v
    for j in HUMAN_JOINTS:
        c = channel(j)
        q = joints[j] + rng.normal(0.0, cfg.joint_noise_rad, n)
        # the human's own range of motion is wider than the robot's; keep within the plausibility bounds
        cols[j] = np.clip(q, c.lower, c.upper)
    values = np.stack([cols[c] for c in HUMAN_CHANNELS], axis=1)
    meta = {
        "space": "human",
        "speed_factor": float(speed_factor),
        "strategy": plan.strategy,
        "goal_m": [float(x) for x in plan.goal_m],
        "events": spec["events"],
        "motion_start_s": float(spec["motion_start_s"]),
        "motion_end_s": float(spec["motion_end_s"]),
        "height_m": body.height_m,
    }
    return Trajectory(t, values, HUMAN_CHANNELS, task=plan.task, name=name, meta=meta)
