"""Emergency stop inside the robot station (real PlaCo, real MuJoCo): category 1 -- controlled stop, then the
simulated actuators are off; commands are not executed until an explicit reset; then a smooth resume."""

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


def test_estop_stops_disables_ignores_commands_and_needs_a_reset():
    st = RobotStation(StationConfig(scene="table_only", cameras=()))
    ref0 = st.controller.current_reference()
    path = minimum_jerk(ref0[RH], ref0[RH] + np.array([0.10, -0.05, 0.10]), np.linspace(0, 1, 200))
    t = 10**12
    seq = 0
    res = []

    def tick(values=None, estops=()):
        nonlocal t, seq
        cmds = []
        if values is not None:
            cmds = [IncomingCommand(seq, t - 750 * MS, values, t)]
            seq += 1
        r = st.tick(t, cmds, estops=estops)
        t += 10 * MS
        res.append(r)
        return r

    for k in range(150):  # blend in, then moving
        v = ref0.copy()
        v[RH] = path[min(k, 199)]
        tick(v)
    assert res[-1].mode == "running"
    moving_ref = res[-1].reference.copy()
    # e-stop while commands keep arriving (moving further): they must not be executed
    r = tick(v, estops=[(0, True)])
    assert r.mode == "estop" and r.info["estop"] == "stopping" and r.info["estop_ack_seq"] == 0
    modes = []
    for k in range(150, 260):
        v = ref0.copy()
        v[RH] = path[min(k, 199)] + np.array([0.0, 0.0, 0.05])
        modes.append(tick(v).mode)
    assert modes[-1] == "disabled" and "estop" in modes
    assert not st.estop.actuators_enabled
    # controlled: the reference decelerated within the bound and ended close to where it was
    refs = np.array([x.reference[RH] for x in res[149:]])
    step = np.linalg.norm(np.diff(refs, axis=0), axis=1)
    assert np.all(np.diff(step) <= 1e-9 + 2.0 * 0.01 * 0.01)
    assert np.linalg.norm(res[-1].reference[RH] - moving_ref[RH]) < 0.02
    assert all(x.source == "estop" for x in res[151:])
    # a reset during the deceleration would have been refused; here it comes after: accepted
    q_disabled = res[-1].q.copy()
    r = tick(v, estops=[(1, False)])
    assert st.estop.state == "clear" and st.estop.actuators_enabled and r.info["estop_ack_seq"] == 1
    # powered again: the held posture is restored (the arms drifted a little while off), then fresh commands
    # resume smoothly
    modes = [tick(v).mode for _ in range(80)]
    assert modes[0] == "resuming" and modes[-1] == "running"
    refs = np.array([x.reference[RH] for x in res[-81:]])
    assert np.max(np.linalg.norm(np.diff(refs, axis=0), axis=1)) < 0.006
    assert np.max(np.abs(q_disabled)) < 10  # finite, sane


def test_actuators_off_means_no_actuator_force():
    """Independent check through MuJoCo itself: with the e-stop complete, actuator forces are zero."""
    st = RobotStation(StationConfig(scene="table_only", cameras=()))
    t = 10**12
    st.tick(t, [IncomingCommand(0, t, st.controller.current_reference(), t)])
    st.tick(t + 10 * MS, estops=[(0, True)])
    for k in range(2, 40):
        r = st.tick(t + k * 10 * MS)
    assert r.mode == "disabled"
    assert np.all(st.sim.data.actuator_force == 0.0)
    st.tick(t + 41 * MS * 10, estops=[(1, False)])
    st.tick(t + 42 * MS * 10)
    assert np.any(st.sim.data.actuator_force != 0.0)


def test_reset_before_the_stop_completes_is_refused():
    st = RobotStation(StationConfig(scene="table_only", cameras=()))
    t = 10**12
    ref = st.controller.current_reference()
    for k in range(60):
        v = ref.copy()
        v[RH] = v[RH] + np.array([0.0, 0.0, 0.002 * k])  # moving up at 0.2 m/s
        st.tick(t, [IncomingCommand(k, t, v, t)])
        t += 10 * MS
    st.tick(t, estops=[(0, True)])
    r = st.tick(t + 10 * MS, estops=[(1, False)])  # still decelerating
    assert r.mode == "estop" and st.estop.resets_refused == 1
