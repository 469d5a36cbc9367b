"""The prescient policy on a continuous stream (rest, motion, rest) with the paper's delay profile.

A small synthetic task set on the 20 command channels (minimum-jerk reaches of one hand to three goals, with
speed and goal scatter) trains a real task library; the policy is run tick by tick exactly as the station
would, through :func:`lab.experiments.simulated_link.simulate_policy`. Properties checked against the
operator's own stream: the compensated reference leads it by L, the uncompensated one lags it by tau_f, limits
hold at every switch, bad commands never stop the robot, and a motion that leaves the predicted one falls back.
"""

from __future__ import annotations

import numpy as np
import pytest

from lab.experiments.simulated_link import forward_delays_s, simulate_policy
from robot_station.motion_segmentation import find_motion
from robot_station.prediction.task_library import TaskLibrary
from robot_station.blending import BlendConfig
from robot_station.prediction.config import OnlineConfig
from robot_station.prescient_policy import PrescientPolicy, PrescientPolicyConfig
from shared.channels import CHANNEL_INDEX, CHANNEL_NAMES, N_CHANNELS, RIGHT_HAND, LEFT_HAND
from shared.trajectory import Trajectory

MS = 1_000_000
DT = 0.01
GOALS = {
    "ReachHigh": ("r", (0.30, -0.10, 0.80)),
    "ReachLow": ("r", (0.32, -0.18, 0.45)),
    "ReachLeft": ("l", (0.30, 0.12, 0.65)),
}


def _base() -> np.ndarray:
    v = np.zeros(N_CHANNELS)
    v[CHANNEL_INDEX["waist_z"]] = 0.6
    v[CHANNEL_INDEX["l_elbow"]] = v[CHANNEL_INDEX["r_elbow"]] = 0.8
    for n, x in zip(LEFT_HAND, (0.12, 0.15, 0.50)):
        v[CHANNEL_INDEX[n]] = x
    for n, x in zip(RIGHT_HAND, (0.12, -0.15, 0.50)):
        v[CHANNEL_INDEX[n]] = x
    return v


def _demo(task: str, rng: np.random.Generator, speed: float | None = None, goal_shift: np.ndarray | None = None) -> Trajectory:
    side, goal = GOALS[task]
    s = rng.uniform(0.85, 1.15) if speed is None else speed
    duration = 8.0 / s
    t = np.arange(0.0, duration + 1.0, DT)
    base = _base()
    g = np.array(goal) + rng.normal(0, 0.015, 3) + (0 if goal_shift is None else goal_shift)
    names = RIGHT_HAND if side == "r" else LEFT_HAND
    idx = [CHANNEL_INDEX[n] for n in names]
    tau = np.clip((t - 1.0) / (0.8 * duration - 1.0), 0, 1)  # 1 s of rest, then the reach
    prof = tau**3 * (10 - 15 * tau + 6 * tau**2)
    v = np.tile(base, (t.shape[0], 1))
    v[:, idx] = base[idx] + prof[:, None] * (g - base[idx])
    elbow = CHANNEL_INDEX[f"{side}_elbow"]
    v[:, elbow] = 0.8 - 0.4 * prof
    v[:, CHANNEL_INDEX["torso_pitch"]] = 0.1 * prof
    v += rng.normal(0, 2e-4, v.shape)
    return Trajectory(t, v, CHANNEL_NAMES, task=task, name=f"{task}")


def _crop(tr: Trajectory) -> Trajectory:
    """The demo cut where the robot's onset/end rule puts its motion (the same time origin as online)."""
    found = find_motion(tr.t_s, tr.values)
    assert found is not None
    keep = (tr.t_s >= found[0]) & (tr.t_s <= found[1])
    return Trajectory(tr.t_s[keep] - tr.t_s[keep][0], tr.values[keep], tr.channels, task=tr.task, name=tr.name)


@pytest.fixture(scope="module")
def library() -> TaskLibrary:
    rng = np.random.default_rng(0)
    demos = {task: [_crop(_demo(task, rng)) for _ in range(6)] for task in GOALS}
    return TaskLibrary.fit(demos)


def _stream(motion: Trajectory, rest_before_s: float = 1.0, rest_after_s: float = 3.0) -> tuple[np.ndarray, np.ndarray, float]:
    n0, n1 = int(rest_before_s / DT), int(rest_after_s / DT)
    v = np.vstack([np.tile(motion.values[0], (n0, 1)), motion.values, np.tile(motion.values[-1], (n1, 1))])
    t = np.arange(v.shape[0]) * DT
    return t, v, rest_before_s


def _hand_error(run, t_s, v, shift_ns: int) -> np.ndarray:
    """Per tick, mean over both hands of |executed - operator command at t + theta_true + shift| [m]."""
    t_cmp = (run.t_robot_ns + run.theta_true_ns + shift_ns - run.t0_operator_ns) * 1e-9
    ok = (t_cmp <= t_s[-1]) & np.all(np.isfinite(run.executed), axis=1)
    ref = np.stack([np.interp(t_cmp, t_s, v[:, j]) for j in range(v.shape[1])], axis=1)
    err = np.zeros(t_cmp.shape[0])
    for hand in (LEFT_HAND, RIGHT_HAND):
        idx = [CHANNEL_INDEX[n] for n in hand]
        err += 0.5 * np.linalg.norm(run.executed[:, idx] - ref[:, idx], axis=1)
    err[~ok] = np.nan
    return err


THETA = 3_200 * MS
L = 750 * MS


FAST = PrescientPolicyConfig(online=OnlineConfig(recognize_after_s=0.5), blend=BlendConfig(transition_s=1.0), recognition="inline")


def _run(library, motion, *, latency=L, theta_est=None, converged=True, corrupt=None, seed=1, config=FAST):
    t, v, _ = _stream(motion)
    d = forward_delays_s(t.shape[0], 0.75, 0.10, np.random.default_rng(seed))
    policy = PrescientPolicy(library, config)
    run = simulate_policy(
        policy.step, t, v, d, theta_true_ns=THETA, theta_est_ns=theta_est, theta_converged=converged,
        playout_latency_ns=latency, corrupt=corrupt,
    )
    return policy, run, t, v


def test_compensated_reference_leads_the_operator_by_L_after_the_transition(library) -> None:
    motion = _demo("ReachHigh", np.random.default_rng(11), speed=1.0)
    policy, run, t, v = _run(library, motion)
    tasks = {i["task"] for i in run.info if i["task"]}
    assert tasks == {"ReachHigh"}
    after = np.flatnonzero(run.blend_weight >= 0.95)
    assert after.size, "the blend never reached 0.95"
    k95 = after[0]
    err_comp = _hand_error(run, t, v, L)
    err_lag = _hand_error(run, t, v, 0)
    # ticks after the transition whose instant t + theta + L is still inside the reach
    t_cmp = (run.t_robot_ns + THETA + L - run.t0_operator_ns) * 1e-9
    moving = (np.arange(t_cmp.shape[0]) >= k95) & (t_cmp <= 1.0 + 1.0 + 0.8 * 8.0 - 1.0)
    assert moving.sum() > 100
    # the reference is where the operator will be L later; it is far from where the operator is now
    assert np.nanmean(err_comp[moving]) < 0.01
    assert np.nanmean(err_lag[moving]) > 3 * np.nanmean(err_comp[moving])
    # published per tick: the eq. 4 quantities
    i = run.info[k95]
    assert i["fallback_reason"] == "" and i["compensated"]
    assert i["tau_b_hat_s"] == pytest.approx(0.75)
    assert 0.4 < i["tau_f_s"] < 1.2
    assert i["horizon_s"] == pytest.approx(i["tau_f_s"] + i["tau_b_hat_s"])
    assert policy.counts["onsets"] == 1 and policy.counts["ends"] == 1


@pytest.mark.slow
def test_without_latency_the_robot_executes_the_newest_command(library) -> None:
    motion = _demo("ReachLow", np.random.default_rng(12), speed=1.0)
    for kwargs in (dict(latency=None), dict(converged=False)):
        _, run, t, v = _run(library, motion, **kwargs)
        assert np.all(run.blend_weight == 0.0)
        assert all(not i["compensated"] and i["horizon_s"] == 0.0 for i in run.info[1:])
        # the executed reference is the newest command: it lags the operator by tau_f (no shift) and the
        # uncompensated error is about the motion over tau_f, far above the compensated one
        err0 = _hand_error(run, t, v, 0)
        err_l = _hand_error(run, t, v, L)
        assert np.nanmean(err_l) > np.nanmean(err0)


@pytest.mark.slow
def test_limits_hold_at_every_switch(library) -> None:
    motion = _demo("ReachLeft", np.random.default_rng(13), speed=1.1)
    cfg = FAST
    _, run, _, _ = _run(library, motion, config=cfg)
    x = run.executed[np.all(np.isfinite(run.executed), axis=1)]
    vel = np.diff(x, axis=0) / DT
    acc = np.diff(vel, axis=0) / DT
    assert np.all(np.abs(vel) <= cfg.limits.v_max + 1e-9)
    assert np.all(np.abs(acc) <= cfg.limits.a_max + 1e-6)
    assert run.info[-1]["max_hand_speed_m_s"] > 0.1


@pytest.mark.slow
def test_bad_commands_are_rejected_without_stopping_the_robot(library) -> None:
    motion = _demo("ReachHigh", np.random.default_rng(14), speed=1.0)

    def corrupt(seq: int, values: np.ndarray) -> np.ndarray:
        if seq % 37 == 0:
            values[CHANNEL_INDEX["r_hand_z"]] = np.nan
        elif seq % 53 == 0:
            values[CHANNEL_INDEX["l_hand_x"]] = 7.0  # 7 m forward
        elif seq % 71 == 0:
            values = values[:5]
        return values

    policy, run, t, v = _run(library, motion, corrupt=corrupt)
    first = int(np.flatnonzero(np.all(np.isfinite(run.executed), axis=1))[0])
    assert first < 120  # the first command arrived after about 0.75 s
    assert np.all(np.isfinite(run.executed[first:]))  # never an invalid reference, never a gap
    assert policy.history.counts["invalid"] == sum(1 for s in range(t.shape[0]) if s % 37 == 0 or s % 53 == 0 or s % 71 == 0)
    after = np.flatnonzero(run.blend_weight >= 0.95)
    assert after.size
    assert np.nanmean(_hand_error(run, t, v, L)[after[0]:after[0] + 200]) < 0.01


def test_a_motion_that_leaves_the_prediction_falls_back_to_delayed(library) -> None:
    # starts like ReachHigh, then turns 25 cm aside after 40 % of the motion
    rng = np.random.default_rng(15)
    motion = _demo("ReachHigh", rng, speed=1.0)
    v = motion.values.copy()
    n = v.shape[0]
    k = int(0.4 * n)
    tau = np.clip((np.arange(n) - k) / (0.3 * n), 0, 1)
    v[:, CHANNEL_INDEX["r_hand_y"]] += -0.25 * tau**3 * (10 - 15 * tau + 6 * tau**2)
    odd = Trajectory(motion.t_s, v, CHANNEL_NAMES, task="Odd")
    policy, run, t, vv = _run(library, odd)
    reasons = [i["fallback_reason"] for i in run.info]
    assert any(r in ("divergence", "novelty", "confidence") for r in reasons)
    # once fallen back, beta ramps down without a jump and the delayed command is executed
    b = run.blend_weight
    assert np.max(np.abs(np.diff(b))) <= DT / PrescientPolicyConfig().blend.fallback_s + 0.05
    fb = [k for k, r in enumerate(reasons) if r in ("divergence", "novelty", "confidence")]
    assert b[fb[-1]] < 1.0


@pytest.mark.slow
def test_background_recognition_gives_the_same_task_and_a_compensated_reference(library) -> None:
    """Recognition in a worker thread: results arrive some ticks later (the simulated ticks here run much faster
    than real time), the task is the same, and the reference still ends up compensated."""
    import time

    motion = _demo("ReachHigh", np.random.default_rng(11), speed=1.0)
    cfg = PrescientPolicyConfig(online=OnlineConfig(recognize_after_s=0.5), blend=BlendConfig(transition_s=1.0),
                                recognition="background")  # fmt: skip
    t, v, _ = _stream(motion)
    d = forward_delays_s(t.shape[0], 0.75, 0.10, np.random.default_rng(1))
    policy = PrescientPolicy(library, cfg)

    def paced(*a, **k):  # give the worker thread a moment each tick, like a real 100 Hz loop would
        time.sleep(0.0005)
        return policy.step(*a, **k)

    try:
        run = simulate_policy(paced, t, v, d, theta_true_ns=THETA, playout_latency_ns=L)
    finally:
        policy.close()
    assert {i["task"] for i in run.info if i["task"]} == {"ReachHigh"}
    assert run.blend_weight.max() >= 0.95


def test_default_policy_recognises_at_the_onset_and_blends_without_a_jump(library) -> None:
    """The defaults (recognition after 0.3 s of motion, 0.3 s sigmoid blend): the task is recognised within
    0.25 s of the tick where the onset is detected, beta moves by at most the sigmoid's steepest slope per tick
    (4.5 / transition_s per second: 0.15 per 10 ms tick) and the executed reference stays within the velocity and
    acceleration limits while it catches up with the prediction."""
    cfg = PrescientPolicyConfig(recognition="inline")
    assert cfg.online.recognize_after_s == pytest.approx(0.3) and cfg.blend.transition_s == pytest.approx(0.3)
    motion = _demo("ReachHigh", np.random.default_rng(16), speed=1.0)
    policy, run, t, v = _run(library, motion, config=cfg)
    k_onset = next(k for k, i in enumerate(run.info) if i["in_motion"])
    k_rec = next(k for k, i in enumerate(run.info) if i["task"] is not None)
    assert 0 <= (k_rec - k_onset) * DT <= 0.25
    assert {i["task"] for i in run.info if i["task"]} == {"ReachHigh"}
    b = run.blend_weight
    assert b.max() == 1.0
    assert np.max(np.abs(np.diff(b))) <= DT * 4.53 / cfg.blend.transition_s + 1e-9
    x = run.executed[np.all(np.isfinite(run.executed), axis=1)]
    vel = np.diff(x, axis=0) / DT
    acc = np.diff(vel, axis=0) / DT
    assert np.all(np.abs(vel) <= cfg.limits.v_max + 1e-9)
    assert np.all(np.abs(acc) <= cfg.limits.a_max + 1e-6)
    # published: the predicted hand std, a positive length while a prediction is executed
    stds = [i["prediction_std_m"] for i in run.info if i["task"] is not None]
    assert all(s is not None and 0.0 < s < 1.0 for s in stds)
