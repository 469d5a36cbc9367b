"""The forearms and hands collide with the table (and the other static furniture) as well as the objects."""

from __future__ import annotations

import numpy as np
import pytest

from robot_station.policy import IncomingCommand
from robot_station.scene import ARM_LINKS, ROBOT_PREFIX
from robot_station.station import RobotStation, StationConfig
from shared.channels import CHANNEL_INDEX, RIGHT_HAND
from shared.min_jerk import min_jerk_profile

RH = np.array([CHANNEL_INDEX[n] for n in RIGHT_HAND])


def _path(p0: np.ndarray, p1: np.ndarray, n: int) -> np.ndarray:
    return p0 + (p1 - p0) * min_jerk_profile(np.arange(1, n + 1) / n)[:, None]


@pytest.mark.slow
def test_a_hand_commanded_down_into_the_table_stops_on_it():
    """The right hand goes above the table, then is commanded 22 cm down, 10 cm below the table top (0.50 m)."""
    st = RobotStation(StationConfig(scene="table_only", cameras=(), telemetry=False))
    m, d = st.sim.model, st.sim.data
    table = m.geom("table_top").id
    ref0 = st.controller.current_reference()
    above, below = np.array([0.30, -0.15, 0.62]), np.array([0.30, -0.15, 0.40])
    hand_path = np.vstack([_path(ref0[RH], above, 150), _path(above, above, 50), _path(above, below, 150),
                           _path(below, below, 200)])  # fmt: skip
    depth, touching = 0.0, 0
    for k, h in enumerate(hand_path):
        ref = ref0.copy()
        ref[RH] = h
        t = k * 10_000_000
        st.tick(t, [IncomingCommand(k, t, ref, t, "run")])
        on_table = [-d.contact[i].dist for i in range(d.ncon) if table in (d.contact[i].geom1, d.contact[i].geom2)]
        depth = max([depth, *on_table])
        touching += bool(on_table)
    assert touching > 150  # it rests on the table for the last 2 s
    assert depth < 0.01  # penetration < 1 cm
    assert st.sim.hand_positions()[1][2] > 0.50  # the hand frame stayed above the table top


def test_only_the_arms_touch_the_static_world():
    st = RobotStation(StationConfig(scene="table_only", cameras=(), telemetry=False))
    m = st.sim.model
    arm_bodies = {m.body(ROBOT_PREFIX + n).id for n in ARM_LINKS}
    table = m.geom("table_top").id
    for g in range(m.ngeom):
        b = int(m.geom_bodyid[g])
        if b not in st.sim._robot_bodies:
            continue
        touches_table = bool(m.geom_contype[g] & m.geom_conaffinity[table]) or bool(m.geom_contype[table] & m.geom_conaffinity[g])
        assert touches_table == (b in arm_bodies and bool(m.geom_contype[g] | m.geom_conaffinity[g])), m.body(b).name
