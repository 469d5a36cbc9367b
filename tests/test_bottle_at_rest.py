"""A bottle left alone stays upright while the robot holds its rest posture (no command at all).

The real :class:`robot_station.station.RobotStation` ticks 60 s of simulation (6000 ticks of 10 ms, no
command: mode ``idle``, the controller holding its initial posture) in every scene variant that has a bottle
and at every Goals position of seed 0 (``operator_station`` presets, 7 training and 10 test grasp points);
the bottle must keep its tilt below 5 degrees and move less than 1 cm.

Before the rest stance of :data:`robot_station.controller.DEFAULT_STANCE` became the operator's rest posture,
the hands rested forward at (0.246, +-0.149, 0.638) m: the convex hull of the right hand's collision mesh
(fingers included) reached x = 0.398 m and y = -0.134 m, inside the bottle of 5 of the 17 Goals positions;
2 of them fell within 1 s (tilt 90 degrees, about 155 mm away), as did the bottle of ``bottle_far_left``
(left hand, 161 mm). The demo's fall came from the same overlap: its first bottle (Multiple Tasks seed 0,
``BottleTable_test_000``) was pushed 4.8 mm at spawn, then knocked over when the first commands (the
operator's rest posture, the hands 16 cm further back and 10 cm lower) arrived and the 0.5 s resume blend
pulled the fingers out of it; lying on its side it rolled to the table's edge (the second test).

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

#: Goals positions of seed 0 the resting right hand used to touch: test grasp point (0.229, -0.220, 0.600) m, 11 cm
#: in front of the resting hand (0.137, -0.164, 0.559) m, so its bottle's near side (x = 0.229 m) is within reach
#: of the fingers (15 cm long, to x = 0.286 m) pointing forward; it was pushed 34.7 mm (tilt at most 11 degrees).
#: Since the hands and wrists make no contact with the bottle (the one-hand grasp rule of
#: robot_station/simulation.py: the fingers close around it), it stands like the others.
_TOUCHED_AT_REST: set[int] = set()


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
             pytest.param(str(SCENE_DIR / "bottle_far_left.json"), id="bottle_far_left")]  # fmt: skip
    for i, g in enumerate(_goal_positions()):
        marks = [pytest.mark.xfail(strict=True, reason="within reach of the resting right hand's fingers")] if i in _TOUCHED_AT_REST else []
        cases.append(pytest.param("BottleTable@" + ",".join(f"{v:.6f}" for v in g), id=f"goals_{i:02d}", marks=marks))
    return cases


def _robot_bottle_contacts(sim, bottle: int) -> int:
    m, d = sim.model, sim.data
    n = 0
    for i in range(d.ncon):
        b1, b2 = int(m.geom_bodyid[d.contact[i].geom1]), int(m.geom_bodyid[d.contact[i].geom2])
        n += (b1 == bottle and b2 in sim._robot_bodies) or (b2 == bottle and b1 in sim._robot_bodies)
    return n


def bottle_at_rest(scene: str, duration_s: float = DURATION_S, *, command: np.ndarray | None = None,
                   command_from_s: float = 1.0) -> dict[str, float]:
    """Tick the robot station with no command for ``duration_s`` of simulation in ``scene``; with ``command`` (20
    channels), that command every tick from ``command_from_s`` on (an operator holding still) [s].

    Returns:
        ``tilt_deg`` (angle of the bottle's axis from the vertical at the end), ``max_tilt_deg`` (over the run),
        ``displacement_m`` (of its centre from where it was spawned, at the end), ``robot_contacts_max``
        (most contacts between a robot geom and the bottle in one tick).
    """
    from robot_station.policy import IncomingCommand
    from robot_station.station import RobotStation, StationConfig

    st = RobotStation(StationConfig(scene=scene, cameras=(), telemetry=False))
    m, d = st.sim.model, st.sim.data
    b = m.body("bottle").id
    p0 = d.xpos[b].copy()
    max_tilt, contacts = 0.0, 0
    first = int(round(command_from_s * 100))
    for k in range(int(round(duration_s * 100))):
        t_ns = k * 10_000_000
        cmds = [IncomingCommand(k - first, t_ns, command.copy(), t_ns, "run")] if command is not None and k >= first else []
        st.tick(t_ns, cmds)
        if k % 10 == 0:
            max_tilt = max(max_tilt, float(np.degrees(np.arccos(np.clip(d.xmat[b][8], -1.0, 1.0)))))
            contacts = max(contacts, _robot_bottle_contacts(st.sim, b))
    tilt = float(np.degrees(np.arccos(np.clip(d.xmat[b][8], -1.0, 1.0))))
    return {"tilt_deg": tilt, "max_tilt_deg": max(max_tilt, tilt), "displacement_m": float(np.linalg.norm(d.xpos[b] - p0)),
            "robot_contacts_max": contacts}  # fmt: skip


@pytest.mark.slow
@pytest.mark.parametrize("scene", _cases())
def test_a_bottle_left_alone_stays_upright_with_the_robot_at_rest(scene):
    r = bottle_at_rest(scene)
    assert r["max_tilt_deg"] < MAX_TILT_DEG and r["displacement_m"] < MAX_DISPLACEMENT_M, f"{scene}: {r}"


def _demo_first_motion():
    """The first motion of the demo (``lab/demo.py``: the first BottleTable test motion of Multiple Tasks, seed
    0): its scene and its first sample (the operator at rest)."""
    try:
        from operator_station.humans.presets import generate_dataset
    except ImportError:
        from operator_station.inputs.presets import generate_dataset
    ds = generate_dataset("multiple-tasks", 0)
    t = sorted((t for t in ds.test if t.task == "BottleTable"), key=lambda t: t.name)[0]
    return "BottleTable@" + ",".join(f"{float(v):.6f}" for v in t.meta["goal_m"]), np.asarray(t.values[0], dtype=float)


@pytest.mark.slow
def test_the_operators_rest_posture_arriving_leaves_the_demos_first_bottle_standing():
    """What the demo does before its first motion: the robot idles, then the operator's rest commands arrive and
    the robot blends to them (0.5 s); the bottle of the first motion must not move."""
    scene, rest = _demo_first_motion()
    r = bottle_at_rest(scene, 10.0, command=rest, command_from_s=2.0)
    assert r["max_tilt_deg"] < MAX_TILT_DEG and r["displacement_m"] < MAX_DISPLACEMENT_M, f"{scene}: {r}"
    assert r["robot_contacts_max"] == 0


if __name__ == "__main__":
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else DURATION_S
    for p in _cases():
        r = bottle_at_rest(p.values[0], seconds)
        ok = r["max_tilt_deg"] < MAX_TILT_DEG and r["displacement_m"] < MAX_DISPLACEMENT_M
        print(f"{p.id:16s} tilt {r['tilt_deg']:6.2f} deg (max {r['max_tilt_deg']:6.2f})  displacement "
              f"{1e3 * r['displacement_m']:6.1f} mm  robot-object contacts {r['robot_contacts_max']}  {'ok' if ok else 'FAILS'}")  # fmt: skip
    scene, rest = _demo_first_motion()
    r = bottle_at_rest(scene, seconds, command=rest, command_from_s=2.0)
    print(f"demo start       tilt {r['tilt_deg']:6.2f} deg (max {r['max_tilt_deg']:6.2f})  displacement "
          f"{1e3 * r['displacement_m']:6.1f} mm  robot-object contacts {r['robot_contacts_max']}")
