"""The plug point: the delay-compensating policy runs inside the station (real PlaCo, real MuJoCo).

A small task library is trained on synthetic right-hand reaches that start from the robot's own rest posture;
one more reach is streamed to the station with a 750 ms forward delay and a 750 ms playout latency. Properties:
the station executes compensated references once the motion is recognised, rejects nothing, and the physics
keeps tracking what is executed.
"""

from __future__ import annotations

import numpy as np
import pytest

import robot_station  # noqa: F401  (chooses the MuJoCo GL backend before mujoco is imported)

pytest.importorskip("placo")
pytest.importorskip("mujoco")
prescient_policy = pytest.importorskip("robot_station.prescient_policy")
task_library = pytest.importorskip("robot_station.prediction.task_library")
segmentation = pytest.importorskip("robot_station.motion_segmentation")

from robot_station.policy import IncomingCommand  # noqa: E402
from robot_station.reference_motion import minimum_jerk  # noqa: E402
from robot_station.station import RobotStation, StationConfig  # noqa: E402
from shared.channels import CHANNEL_INDEX, CHANNEL_NAMES  # noqa: E402
from shared.trajectory import Trajectory  # noqa: E402

MS = 1_000_000
DT = 0.01
RH = [CHANNEL_INDEX[n] for n in ("r_hand_x", "r_hand_y", "r_hand_z")]
GOALS = {"ReachUp": np.array([0.06, -0.02, 0.09]), "ReachOut": np.array([0.08, -0.08, -0.02])}


def _demo(rest: np.ndarray, task: str, rng: np.random.Generator, speed: float) -> tuple[np.ndarray, np.ndarray]:
    """1 s rest, a minimum-jerk reach of the right hand lasting 1.5 s / speed, 2 s rest (100 Hz)."""
    n_reach = int(round(1.5 / speed / DT))
    goal = rest[RH] + GOALS[task] + rng.normal(0, 0.005, 3)
    v = np.tile(rest, (100 + n_reach + 200, 1))
    v[100 : 100 + n_reach, RH] = minimum_jerk(rest[RH], goal, np.arange(1, n_reach + 1) / n_reach)
    v[100 + n_reach :, RH] = goal
    v += rng.normal(0, 1e-4, v.shape)
    return np.arange(v.shape[0]) * DT, v


@pytest.mark.slow
def test_the_prescient_policy_plugs_into_the_station():
    station = RobotStation(StationConfig(scene="table_only", cameras=()))
    rest = station.controller.current_reference()
    rng = np.random.default_rng(0)
    demos = {}
    for task in GOALS:
        demos[task] = []
        for _ in range(6):
            t, v = _demo(rest, task, rng, rng.uniform(0.85, 1.15))
            on, end = segmentation.find_motion(t, v)
            keep = (t >= on) & (t <= end)
            demos[task].append(Trajectory(t[keep] - t[keep][0], v[keep], CHANNEL_NAMES, task=task))
    library = task_library.TaskLibrary.fit(demos)
    cfg = prescient_policy.PrescientPolicyConfig()
    station.policy = prescient_policy.PrescientPolicy(library, cfg)

    t, v = _demo(rest, "ReachUp", np.random.default_rng(5), 1.0)
    delay = 75  # ticks of forward delay (750 ms)
    t0 = 10**12
    sources, errors = {}, []
    for k in range(len(t) + delay):
        now = t0 + k * 10 * MS
        j = k - delay
        cmds = [IncomingCommand(j, t0 + j * 10 * MS, v[j], now)] if j >= 0 else []
        res = station.tick(now, cmds, theta_ns=0, theta_converged=True, playout_latency_ns=750 * MS)
        sources[res.source] = sources.get(res.source, 0) + 1
        errors.append(np.linalg.norm(res.r_hand - res.reference[RH]))
    assert sources.get("compensated", 0) + sources.get("blend", 0) > 50, sources
    assert not station.rejected
    assert station.stops == 0
    assert 1e3 * np.percentile(errors, 95) < 5.0  # the physics tracks what the policy executes
