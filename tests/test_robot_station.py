"""The station's tick logic with real PlaCo solves and real MuJoCo physics (no network, time passed in)."""

from __future__ import annotations

import numpy as np
import pytest

import robot_station  # noqa: F401  (chooses the MuJoCo GL backend before mujoco is imported)

pytest.importorskip("placo")
pytest.importorskip("mujoco")

from robot_station.policy import IncomingCommand  # noqa: E402
from robot_station.reference_motion import generate_reference, minimum_jerk  # noqa: E402
from robot_station.station import RobotStation, StationConfig  # noqa: E402
from shared.channels import CHANNEL_INDEX  # noqa: E402

MS = 1_000_000
LH = slice(3, 6)
RH = slice(6, 9)
assert [CHANNEL_INDEX[n] for n in ("l_hand_x", "r_hand_x")] == [3, 6]


class Driver:
    """Feeds a station one tick at a time on a simulated robot clock (commands arrive with a fixed delay)."""

    def __init__(self, scene: str = "table_only", delay_ms: float = 0.0, **cfg) -> None:
        self.station = RobotStation(StationConfig(scene=scene, cameras=(), **cfg))
        self.t = 10**12
        self.seq = 0
        self.delay_ns = int(delay_ms * MS)
        self.results = []

    def tick(self, values: np.ndarray | None = None, extra: list[IncomingCommand] | None = None):
        cmds = list(extra or [])
        if values is not None:
            cmds.append(IncomingCommand(self.seq, self.t - self.delay_ns, np.array(values, dtype=float), self.t))
            self.seq += 1
        res = self.station.tick(self.t, cmds)
        self.t += 10 * MS
        self.results.append(res)
        return res


def test_invalid_references_are_rejected_with_a_counted_reason_and_the_robot_keeps_going():
    d = Driver()
    good = d.station.controller.current_reference()
    nan = good.copy()
    nan[CHANNEL_INDEX["r_hand_y"]] = np.nan
    absurd = good.copy()
    absurd[CHANNEL_INDEX["l_hand_x"]] = 5.0  # 5 m in front of the robot
    inf = good.copy()
    inf[CHANNEL_INDEX["torso_pitch"]] = np.inf
    bad = [
        IncomingCommand(100, d.t, nan, d.t),
        IncomingCommand(101, d.t, good[:19], d.t),  # wrong channel set
        IncomingCommand(102, d.t, absurd, d.t),
        IncomingCommand(103, d.t, inf, d.t),
    ]
    res = d.tick(extra=bad)
    assert res.rejected == 4
    assert dict(d.station.rejected) == {"nan": 2, "channels": 1, "range": 1}
    assert d.station.accepted == 0 and res.mode == "idle" and res.source == "hold"
    for _ in range(20):
        res = d.tick(good)
    assert d.station.accepted == 20 and np.all(np.isfinite(res.reference)) and np.all(np.isfinite(res.q))
    assert d.station.counters()["commands_rejected"] == {"nan": 2, "channels": 1, "range": 1}


def test_hands_track_a_moving_reference_under_physics():
    """Reachable minimum-jerk reaches at human speed: hand reference vs hand achieved in MuJoCo."""
    d = Driver()
    refs = generate_reference(np.random.default_rng(7), 4.0)
    errors = []
    for k, r in enumerate(refs):
        res = d.tick(r)
        if res.mode == "running":
            errors += [np.linalg.norm(res.l_hand - res.reference[LH]), np.linalg.norm(res.r_hand - res.reference[RH])]
    e_mm = 1e3 * np.array(errors)
    assert len(e_mm) > 500
    assert np.percentile(e_mm, 50) < 1.0
    assert np.percentile(e_mm, 95) < 5.0
    speeds = np.linalg.norm(np.diff(refs[:, RH], axis=0), axis=1) / 0.01
    assert speeds.max() > 0.2  # the reference really moved at human speed


class ExtrapolatingPolicy:
    """Runs ahead of the newest command at its measured velocity, like a predictor would (a reference that keeps
    moving when the commands stop, so the stop has something to decelerate)."""

    name = "extrapolating"

    def __init__(self) -> None:
        self.cmds: list[IncomingCommand] = []

    def step(self, now_ns, received, *, theta_ns=None, theta_converged=False, playout_latency_ns=None):
        from robot_station.policy import PolicyResult

        self.cmds += list(received)
        if not self.cmds:
            return PolicyResult(None, {})
        c = self.cmds[-1]
        if len(self.cmds) < 2:
            return PolicyResult(c.values, {})
        p = self.cmds[-2]
        v = (c.values - p.values) / ((c.t_operator_ns - p.t_operator_ns) * 1e-9)
        return PolicyResult(c.values + v * (now_ns - c.t_arrival_ns) * 1e-9, {})


@pytest.mark.parametrize("policy", ["delayed", "extrapolating"])
def test_watchdog_stops_holds_the_posture_and_resumes_smoothly(policy):
    from robot_station.deadman import DeadmanConfig

    # a long constant delay is not a fault; no deadman continuation here (tests/test_deadman_station.py has it)
    d = Driver(delay_ms=750.0, deadman=DeadmanConfig(continue_s=0.0))
    if policy == "extrapolating":
        d.station.policy = ExtrapolatingPolicy()
    ref = d.station.controller.current_reference()
    start = ref[RH].copy()
    path = minimum_jerk(start, start + np.array([0.10, -0.05, 0.08]), np.linspace(0, 1, 100))
    for k in range(60):  # the 0.5 s start-up blend, then running
        d.tick(ref)
    assert d.results[-1].mode == "running"
    for k in range(50):  # moving fast when the commands stop (mid-reach, about 0.27 m/s)
        ref = ref.copy()
        ref[RH] = path[k]
        d.tick(ref)
    moving = d.results[-1]
    assert np.linalg.norm(d.results[-1].reference[RH] - d.results[-2].reference[RH]) > 1e-3
    # commands stop: period + 200 ms after the last arrival the station stops, then holds
    modes = [d.tick().mode for _ in range(100)]
    first_stop = next(i for i, m in enumerate(modes) if m in ("stopping", "stopped"))
    assert 19 <= first_stop <= 21
    assert all(m in ("stopping", "stopped") for m in modes[first_stop:])
    assert modes[-1] == "stopped" and d.station.stops == 1 and d.station.watchdog.trips == 1
    if policy == "extrapolating":
        assert "stopping" in modes  # it was still moving: it decelerated first
    refs = np.array([r.reference for r in d.results[-100 + first_stop - 1 :]])
    step = np.linalg.norm(np.diff(refs[:, RH], axis=0), axis=1)
    assert np.all(np.diff(step) <= 1e-9 + 2.0 * 0.01 * 0.01)  # per-tick speed falls by <= 2 m/s^2 * dt
    assert np.all(step[-20:] == 0.0)  # then held exactly
    held = d.results[-1]
    np.testing.assert_allclose(held.r_hand, held.reference[RH], atol=2e-3)  # the physics holds it (powered)
    assert np.linalg.norm(held.r_hand - moving.r_hand) < 0.1  # it did not run off
    assert np.linalg.norm(d.results[-1].r_hand - d.results[-11].r_hand) < 2e-4  # standing still
    # fresh commands (towards the start again): resume without a jump
    new = ref.copy()
    new[RH] = start
    modes = [d.tick(new).mode for _ in range(80)]
    assert modes[0] == "resuming" and modes[-1] == "running" and d.station.resumes == 1
    refs = np.array([r.reference for r in d.results[-81:]])
    assert np.max(np.linalg.norm(np.diff(refs[:, RH], axis=0), axis=1)) < 0.006  # < 0.6 m/s: no jump
    np.testing.assert_allclose(d.results[-1].reference[RH], start, atol=1e-6)


def test_no_command_ever_means_holding_the_initial_posture_without_a_stop():
    d = Driver()
    q0 = d.station.sim.joint_positions()
    for _ in range(50):
        res = d.tick()
    assert res.mode == "idle" and d.station.stops == 0
    assert np.max(np.abs(res.q - q0)) < 0.01


def test_pressing_the_box_with_both_hands_grasps_it_and_lifting_carries_it():
    d = Driver(scene="box_table")
    ref = d.station.controller.current_reference()
    box0 = d.station.sim.object_position("box")

    def move(l, r, n=100, hold=30):
        nonlocal ref
        L = minimum_jerk(ref[LH].copy(), np.array(l), np.arange(1, n + 1) / n)
        R = minimum_jerk(ref[RH].copy(), np.array(r), np.arange(1, n + 1) / n)
        for k in range(n + hold):
            ref = ref.copy()
            ref[LH], ref[RH] = L[min(k, n - 1)], R[min(k, n - 1)]
            d.tick(ref)

    x, z = box0[0] - 0.01, box0[2] + 0.03
    move([x, 0.16, z], [x, -0.16, z])  # beside the box
    assert not d.station.sim.grasped
    move([x, 0.09, z], [x, -0.09, z])  # press its sides (it is 0.20 m wide)
    assert d.station.sim.grasped
    move([x, 0.09, z + 0.10], [x, -0.09, z + 0.10])  # lift 10 cm
    lifted = d.station.sim.object_position("box")
    assert lifted[2] > box0[2] + 0.08
    move([x, 0.16, z + 0.10], [x, -0.16, z + 0.10])  # open the hands: released, it falls back on the table
    assert not d.station.sim.grasped
    for _ in range(50):
        d.tick(ref)
    assert abs(d.station.sim.object_position("box")[2] - box0[2]) < 0.01


def test_telemetry_survives_the_wire_even_with_non_finite_policy_facts():
    from robot_station.model import JOINT_NAMES
    from robot_station.station import telemetry_message
    from shared.messages import Telemetry, decode

    d = Driver()
    res = d.tick(d.station.controller.current_reference())
    res.info["confidence"] = float("nan")  # what a policy might report before recognition
    msg = decode(telemetry_message(res, 42).encode())
    assert isinstance(msg, Telemetry) and msg.seq == 42
    assert msg.joint_names == JOINT_NAMES
    np.testing.assert_array_equal(msg.joint_positions, res.q)
    np.testing.assert_array_equal(msg.reference, res.reference)
    np.testing.assert_array_equal(msg.r_hand, res.r_hand)
    assert msg.reference_source == res.source and msg.info["mode"] == res.mode
    assert "confidence" not in msg.info
