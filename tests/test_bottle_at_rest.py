"""A bottle left alone stays upright while the robot holds its rest posture (no command at all).

The real :class:`robot_station.station.RobotStation` ticks 60 s of simulation (6000 ticks of 10 ms, no
command: mode ``idle``, the controller holding its initial posture) in every scene variant that has a bottle
and at every Goals position of seed 0 (``operator_station`` presets, 7 training and 10 test grasp points);
the bottle must keep its tilt below 5 degrees and move less than 1 cm.

Cases marked ``xfail`` are the ones that fail today (``strict``: they fail the suite once fixed, so the mark
is then removed). Measured with the stance of ``robot_station.controller.DEFAULT_STANCE`` (hands forward at
(0.246, +-0.149, 0.638) m): the convex hull of the right hand's collision mesh (fingers included) reaches
x = 0.398 m and y = -0.134 m, inside the bottle of 5 of the 17 Goals positions; 3 of them knock it over
within 1 s (tilt 90 degrees, about 155 mm away), as does the left hand in ``bottle_far_left`` (161 mm).

Run as a script to print the table: ``python3 tests/test_bottle_at_rest.py [seconds]``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

DURATION_S = 60.0
MAX_TILT_DEG = 5.0
MAX_DISPLACEMENT_M = 0.01
SCENE_DIR = Path(__file__).resolve().parents[1] / "deploy" / "scenes"

#: Goals grasp points of seed 0 whose bottle the resting right hand knocks over today (index in train + test)
_FALLS_TODAY = {4, 8}
#: touched today but still within the limits: train 0 (3.2 mm), train 1 (1.0 mm), test 5 (0.3 mm)


def _goal_positions() -> list[tuple[float, float, float]]:
    try:
        from operator_station.humans.presets import goal_positions
    except ImportError:  # the presets' module before the operator model moved to operator_station/humans/
        from operator_station.inputs.presets import goal_positions
    train, test = goal_positions(0, 7, 10)
    return [*train, *test]


def _cases() -> list:
    cases = [pytest.param("bottle_table", id="bottle_table"), pytest.param("bottle_box", id="bottle_box"),
             pytest.param("obstacles", id="obstacles"),
             pytest.param(str(SCENE_DIR / "bottle_far_left.json"), id="bottle_far_left",
                          marks=pytest.mark.xfail(strict=True, reason="the resting left hand's fingers knock it over"))]  # fmt: skip
    for i, g in enumerate(_goal_positions()):
        marks = [pytest.mark.xfail(strict=True, reason="the resting right hand's fingers knock it over")] if i in _FALLS_TODAY else []
        cases.append(pytest.param("BottleTable@" + ",".join(f"{v:.6f}" for v in g), id=f"goals_{i:02d}", marks=marks))
    return cases


def bottle_at_rest(scene: str, duration_s: float = DURATION_S) -> dict[str, float]:
    """Tick the robot station with no command for ``duration_s`` of simulation in ``scene``.

    Returns:
        ``tilt_deg`` (angle of the bottle's axis from the vertical at the end), ``max_tilt_deg`` (over the run),
        ``displacement_m`` (of its centre from where it was spawned, at the end), ``robot_contacts_max``
        (most contacts between a robot geom and an object in one tick).
    """
    from robot_station.station import RobotStation, StationConfig

    st = RobotStation(StationConfig(scene=scene, cameras=(), telemetry=False))
    m, d = st.sim.model, st.sim.data
    b = m.body("bottle").id
    p0 = d.xpos[b].copy()
    max_tilt, contacts = 0.0, 0
    for k in range(int(round(duration_s * 100))):
        st.tick(k * 10_000_000)
        if k % 10 == 0:
            max_tilt = max(max_tilt, float(np.degrees(np.arccos(np.clip(d.xmat[b][8], -1.0, 1.0)))))
            contacts = max(contacts, st.sim.robot_object_contacts())
    tilt = float(np.degrees(np.arccos(np.clip(d.xmat[b][8], -1.0, 1.0))))
    return {"tilt_deg": tilt, "max_tilt_deg": max(max_tilt, tilt), "displacement_m": float(np.linalg.norm(d.xpos[b] - p0)),
            "robot_contacts_max": contacts}  # fmt: skip


@pytest.mark.slow
@pytest.mark.parametrize("scene", _cases())
def test_a_bottle_left_alone_stays_upright_with_the_robot_at_rest(scene):
    r = bottle_at_rest(scene)
    assert r["max_tilt_deg"] < MAX_TILT_DEG and r["displacement_m"] < MAX_DISPLACEMENT_M, f"{scene}: {r}"


if __name__ == "__main__":
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else DURATION_S
    for p in _cases():
        r = bottle_at_rest(p.values[0], seconds)
        ok = r["max_tilt_deg"] < MAX_TILT_DEG and r["displacement_m"] < MAX_DISPLACEMENT_M
        print(f"{p.id:16s} tilt {r['tilt_deg']:6.2f} deg (max {r['max_tilt_deg']:6.2f})  displacement "
              f"{1e3 * r['displacement_m']:6.1f} mm  robot-object contacts {r['robot_contacts_max']}  {'ok' if ok else 'FAILS'}")  # fmt: skip
