"""The fast/online agreement machinery: the relative check, the choice of motions, the robot recording read back,
and the replay of an online run's received commands against the fast mode stepped on the same delays."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lab.experiments.compensation import (
    CompensationExperimentConfig,
    pick_motions,
    relative_agreement,
    replay_online_inputs,
    run_condition,
)
from lab.experiments.online import OnlineRun, ReceivedCommands, read_robot_recording
from lab.experiments.session import build_session
from lab.experiments.simulated_link import SimulatedRun, simulate_policy
from robot_station.policy import DelayedPolicy
from shared.channels import CHANNEL_INDEX, CHANNEL_NAMES, N_CHANNELS
from shared.errors import ConfigError
from shared.trajectory import Trajectory

MS = 1_000_000
T0_OP = 10**12
THETA = 3_200 * MS


def test_relative_agreement_is_relative_to_the_fast_figure() -> None:
    a = relative_agreement(2.0, 2.39, rel=0.2)
    assert a["agree"] and a["tolerance"] == pytest.approx(0.4) and a["relative_difference"] == pytest.approx(0.195)
    assert not relative_agreement(2.0, 2.41, rel=0.2)["agree"]
    assert not relative_agreement(2.0, 1.59, rel=0.2)["agree"]
    # no absolute floor any more: 0.5 cm against 0.7 cm is 40 % apart
    assert not relative_agreement(0.5, 0.7, rel=0.2)["agree"]
    assert not relative_agreement(None, 1.0, rel=0.2)["agree"]
    assert not relative_agreement(1.0, float("nan"), rel=0.2)["agree"]
    with pytest.raises(ConfigError):
        relative_agreement(1.0, 1.0, rel=-0.1)


def _traj(task: str, k: int) -> Trajectory:
    t = np.arange(0, 1.0, 0.01)
    return Trajectory(t, np.zeros((t.shape[0], N_CHANNELS)), CHANNEL_NAMES, task=task, name=f"{task}_{k}")


@settings(max_examples=50, deadline=None)
@given(counts=st.lists(st.integers(1, 4), min_size=1, max_size=6), n=st.integers(1, 30))
def test_pick_motions_covers_every_task_before_repeating_one(counts: list[int], n: int) -> None:
    test = [_traj(f"T{i}", k) for i, c in enumerate(counts) for k in range(c)]
    got = pick_motions(test, n)
    assert len(got) == min(n, len(test))
    assert len({g.name for g in got}) == len(got)
    per_task = {}
    for g in got:
        per_task[g.task] = per_task.get(g.task, 0) + 1
    # round-robin: no task has two more motions than another task that still had motions left
    for i, c in enumerate(counts):
        for j, c2 in enumerate(counts):
            ni, nj = per_task.get(f"T{i}", 0), per_task.get(f"T{j}", 0)
            if nj < c2:
                assert ni <= nj + 1
    # within a task the recorded order is kept
    for task in per_task:
        ks = [int(g.name.split("_")[1]) for g in got if g.task == task]
        assert ks == list(range(len(ks)))


def test_forward_delays_are_arrival_plus_theta_minus_stamp() -> None:
    c = ReceivedCommands(seq=np.array([0, 1]), t_operator_ns=np.array([T0_OP, T0_OP + 10 * MS]),
                         t_arrival_ns=np.array([T0_OP - THETA + 750 * MS, T0_OP - THETA + 700 * MS]),
                         values=np.zeros((2, N_CHANNELS)))  # fmt: skip
    np.testing.assert_allclose(c.forward_delays_s(THETA), [0.75, 0.69])


def test_robot_recording_reads_back_ticks_and_first_arrivals(tmp_path) -> None:
    """Written with the robot station's own recorder, read back: ticks in order, one command per sequence
    number (a duplicate keeps its first arrival)."""
    from types import SimpleNamespace

    from robot_station.recorder import RobotRecorder

    path = tmp_path / "robot.mcap"
    v = np.arange(N_CHANNELS, dtype=float)
    cmd = lambda seq, t_arr: SimpleNamespace(seq=seq, t_operator_ns=T0_OP + seq * 10 * MS, values=v + seq,  # noqa: E731
                                             t_arrival_ns=t_arr)
    with RobotRecorder(str(path), {"policy": "delayed"}) as rec:
        rec.on_commands([cmd(1, 5_000 * MS), cmd(0, 5_010 * MS), cmd(1, 5_020 * MS)])
        for k in range(3):
            rec.on_tick(SimpleNamespace(reference_seq=1, t_robot_ns=5_000 * MS + k * 10 * MS, reference=v * k,
                                        l_hand=np.zeros(3), r_hand=np.zeros(3), com=np.zeros(3), q=np.zeros(32),
                                        source="delayed", info={"blend_weight": 0.0, "compensated": 0}))  # fmt: skip
    ticks, cmds = read_robot_recording(path)
    assert [t for t, _, _ in ticks] == [5_000 * MS, 5_010 * MS, 5_020 * MS]
    np.testing.assert_array_equal(ticks[2][1], v * 2)
    assert cmds is not None
    assert cmds.seq.tolist() == [0, 1]
    assert cmds.t_arrival_ns.tolist() == [5_010 * MS, 5_000 * MS]
    np.testing.assert_array_equal(cmds.values[1], v + 1)


def _session():
    t = np.arange(0, 6.0, 0.01)
    v = np.zeros((t.shape[0], N_CHANNELS))
    v[:, CHANNEL_INDEX["waist_z"]] = 0.6
    # a 20 cm reach in 0.6 s (min-jerk, peak 0.63 m/s): jittery arrivals make the newest command jump by several
    # samples, beyond the prescient policy's acceleration limit
    x = np.clip((t - 1.0) / 0.6, 0, 1)
    v[:, CHANNEL_INDEX["r_hand_x"]] = 0.2 + 0.2 * x**3 * (10 - 15 * x + 6 * x**2)
    return build_session([Trajectory(t, v, CHANNEL_NAMES, task="T", name="m")], lead_in_s=1.0)


def test_replay_of_received_commands_equals_the_fast_mode_on_the_same_delays() -> None:
    """Second implementation: an online run's record built from the fast mode's own delays replays to exactly
    the fast mode's ticks (same executed references, same tick times)."""
    session = _session()
    rng = np.random.default_rng(4)
    d = np.maximum(rng.normal(0.75, 0.1, session.t_s.shape[0]), 0.0)
    fast = simulate_policy(DelayedPolicy().step, session.t_s, session.values, d, theta_true_ns=THETA,
                           playout_latency_ns=None, t0_operator_ns=T0_OP, extra_s=1.5)  # fmt: skip
    stamp = T0_OP + np.round(session.t_s * 1e9).astype(np.int64)
    cmds = ReceivedCommands(seq=np.arange(stamp.shape[0]), t_operator_ns=stamp,
                            t_arrival_ns=stamp - THETA + np.round(d * 1e9).astype(np.int64), values=session.values)  # fmt: skip
    online = OnlineRun(run=SimulatedRun(fast.t_robot_ns, fast.executed, fast.blend_weight, fast.info, THETA, THETA, None, T0_OP),
                       n_telemetry=0, operator_stats={}, theta_est_ns=None, logs={}, commands=cmds)  # fmt: skip
    replay = replay_online_inputs(None, online, CompensationExperimentConfig(), compensated=False,  # type: ignore[arg-type]
                                  playout_latency_ns=750 * MS)  # fmt: skip
    n = min(replay.t_robot_ns.shape[0], fast.t_robot_ns.shape[0])
    assert n >= fast.t_robot_ns.shape[0] - 1
    np.testing.assert_array_equal(replay.t_robot_ns[:n], fast.t_robot_ns[:n])
    np.testing.assert_array_equal(replay.executed[:n], fast.executed[:n])


def test_uncompensated_fast_run_executes_the_newest_command_by_sequence() -> None:
    """The fast mode's uncompensated run is the station's delayed policy: at every tick the command with the
    highest sequence number among those arrived (computed here independently), without rate limiting."""
    from robot_station.prediction.task_library import TaskLibrary

    session = _session()
    cfg = CompensationExperimentConfig()
    lib = TaskLibrary.fit({"T": [Trajectory(session.t_s[:300], session.values[:300], CHANNEL_NAMES, task="T", name="a"),
                                 Trajectory(session.t_s[:300], session.values[:300] + 1e-3, CHANNEL_NAMES, task="T", name="b")]})  # fmt: skip
    _, uncomp, fwd, _, _ = run_condition(lib, session, 1.5, np.random.default_rng(1), cfg)
    stamp_rel_ns = np.round(session.t_s * 1e9).astype(np.int64)
    arrival_rel = stamp_rel_ns + np.round(fwd * 1e9).astype(np.int64)  # relative to the first tick
    tick_rel = uncomp.t_robot_ns - uncomp.t_robot_ns[0]
    for k in range(0, tick_rel.shape[0], 7):
        arrived = np.flatnonzero(arrival_rel <= tick_rel[k])
        if arrived.size == 0:
            assert np.all(np.isnan(uncomp.executed[k]))
        else:
            np.testing.assert_array_equal(uncomp.executed[k], session.values[arrived.max()])
