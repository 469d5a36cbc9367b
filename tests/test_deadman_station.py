"""The deadman inside the robot station (real PlaCo solves, real MuJoCo physics, time passed in): a gap shorter
than the continuation is bridged by the policy's output without a stop; a longer one ends in a category-2 stop
``period + timeout + continue_s`` after the last arrival, with the actuators powered."""

from __future__ import annotations

import numpy as np
import pytest

import robot_station  # noqa: F401  (chooses the MuJoCo GL backend before mujoco is imported)

pytest.importorskip("placo")
pytest.importorskip("mujoco")

from robot_station.policy import IncomingCommand  # noqa: E402
from robot_station.reference_motion import minimum_jerk  # noqa: E402
from robot_station.station import RobotStation, StationConfig  # noqa: E402

MS = 1_000_000
RH = slice(6, 9)


class _Extrapolating:
    """Runs ahead of the newest command at its velocity (what a predictor does when commands stop)."""

    name = "extrapolating"

    def __init__(self) -> None:
        self.cmds: list[IncomingCommand] = []

    def step(self, now_ns, received, *, theta_ns=None, theta_converged=False, playout_latency_ns=None):
        from robot_station.policy import PolicyResult

        self.cmds = (self.cmds + list(received))[-2:]
        if len(self.cmds) < 2:
            return PolicyResult(self.cmds[-1].values if self.cmds else None, {})
        p, c = self.cmds
        v = (c.values - p.values) / ((c.t_operator_ns - p.t_operator_ns) * 1e-9)
        return PolicyResult(c.values + v * (now_ns - c.t_arrival_ns) * 1e-9, {})


def _station():
    st = RobotStation(StationConfig(scene="table_only", cameras=()))
    st.policy = _Extrapolating()
    return st


def _drive(st, n_before: int, gap_ticks: int, n_after: int):
    """Slow reach of the right hand (0.05 m/s) commanded every tick, silent for ``gap_ticks``; returns results."""
    ref0 = st.controller.current_reference()
    t0 = 10**12
    path = minimum_jerk(ref0[RH], ref0[RH] + np.array([0.0, -0.10, 0.10]), np.linspace(0, 1, n_before + gap_ticks + n_after))
    out, seq = [], 0
    for k in range(n_before + gap_ticks + n_after):
        now = t0 + k * 10 * MS
        cmds = []
        if not n_before <= k < n_before + gap_ticks:
            v = ref0.copy()
            v[RH] = path[k]
            cmds = [IncomingCommand(seq, now - 750 * MS, v, now)]
            seq += 1
        out.append(st.tick(now, cmds))
    return out


def test_a_gap_shorter_than_timeout_plus_continuation_is_bridged_without_a_stop():
    st = _station()
    res = _drive(st, 100, 60, 60)  # 600 ms silent: the watchdog fires at 210 ms, the continuation covers the rest
    modes = [r.mode for r in res]
    assert "continuing" in modes and "stopping" not in modes and "stopped" not in modes
    assert st.stops == 0 and st.deadman.continuations == 1
    i = modes.index("continuing")
    assert i - 100 in (21, 22)  # first tick more than period + timeout after the last arrival (tick 99)
    assert res[i].source == "continue"
    # during the continuation the reference kept moving (the policy's extrapolation) at the speed it had
    refs = np.array([r.reference[RH] for r in res[95:175]])
    step = np.linalg.norm(np.diff(refs, axis=0), axis=1)
    assert step[10:60].min() > 0.5 * step[:4].mean() and step[10:60].max() < 1.5 * step[:4].mean()
    # when commands come back, the policy's output goes back to them (here the extrapolation had overshot the
    # slowing reach by a few millimetres: the policy's business, the prescient one blends)
    assert step.max() < 0.01
    assert modes[-1] == "running"


def test_a_long_gap_stops_at_timeout_plus_continuation():
    st = _station()
    res = _drive(st, 100, 150, 0)
    modes = [r.mode for r in res]
    first_stop = next(i for i, m in enumerate(modes) if m in ("stopping", "stopped"))
    # last arrival at tick 99; fires after period + 200 ms (tick 121), stops 0.5 s later (tick 171)
    assert first_stop - 99 == 72, first_stop
    assert all(m == "continuing" for m in modes[121:first_stop])
    assert modes[-1] == "stopped" and st.stops == 1
    held = res[-1]
    np.testing.assert_allclose(held.r_hand, held.reference[RH], atol=2e-3)  # held with the actuators powered
    assert held.info["estop"] == "clear"


def test_after_an_operator_restart_its_commands_resume_the_stopped_robot():
    """The restarted operator (a new run) counts from seq 0 again: the robot resumes and executes them."""
    st = RobotStation(StationConfig(scene="table_only", cameras=()))
    ref0 = st.controller.current_reference()
    t = 10**12
    for k in range(100):
        st.tick(t, [IncomingCommand(1000 + k, t - 750 * MS, ref0, t, "run-a")])
        t += 10 * MS
    for _ in range(150):  # the operator is gone: continuation, then the stop
        r = st.tick(t)
        t += 10 * MS
    assert r.mode == "stopped"
    moved = ref0.copy()
    moved[RH] = moved[RH] + np.array([0.0, 0.0, 0.03])
    modes = []
    for k in range(100):  # the new run: seq from 0, sent later
        r = st.tick(t, [IncomingCommand(k, t - 750 * MS, moved, t, "run-b")])
        modes.append(r.mode)
        t += 10 * MS
    assert modes[0] == "resuming" and modes[-1] == "running" and st.operator_restarts == 1
    np.testing.assert_allclose(r.reference[RH], moved[RH], atol=1e-6)
    # an out-of-order command of the same run (lower seq, earlier send time) is no restart
    st.tick(t, [IncomingCommand(50, t - 2000 * MS, ref0, t, "run-b")])
    assert st.operator_restarts == 1
