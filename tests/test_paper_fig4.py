"""The paper's Fig. 4 protocol (whole-trajectory error, duration given or estimated) on analytic motions."""

from __future__ import annotations

import numpy as np
import pytest

from lab.experiments.paper_fig4 import STAGES, _with_true_duration, paper_protocol_motion, summarise_paper_protocol
from robot_station.prediction import TaskLibrary
from robot_station.prediction.synthetic import SyntheticTasks


@pytest.fixture(scope="module")
def setup():
    st = SyntheticTasks(n_tasks=3, n_channels=6)
    demos = st.demos(6, np.random.default_rng(0))
    # the protocol is on BottleTable: name the analytic tasks like the paper's, hands as the channels
    names = {"task0": "BottleTable", "task1": "PickBoxLow", "task2": "PlaceBoxHigh"}
    hands = ("l_hand_x", "l_hand_y", "l_hand_z", "r_hand_x", "r_hand_y", "r_hand_z")
    relabel = lambda t: type(t)(t.t_s, t.values, hands, names[t.task], t.name, t.meta)  # noqa: E731
    lib = TaskLibrary.fit({names[k]: [relabel(t) for t in v] for k, v in demos.items()}, channels=hands)
    test = relabel(st.demo(0, np.random.default_rng(9), speed=1.2, goal_offset=np.full(6, 0.01)))
    return lib, test


def test_given_duration_sets_the_speed_from_the_true_duration(setup):
    lib, test = setup
    rec = lib.recognize(test.t_s[:30], test.values[:30])
    given = _with_true_duration(lib, rec, test.duration_s)
    assert given.duration_s == pytest.approx(test.duration_s)
    assert given.alpha * test.duration_s == pytest.approx(lib.task(rec.task).duration_s)


def test_errors_fall_as_the_motion_is_observed_and_the_summary_keeps_the_paper_beside(setup):
    lib, test = setup
    n = int(np.searchsorted(test.t_s, 0.1 * test.duration_s, side="right"))
    m = paper_protocol_motion(lib, test, lib.recognize(test.t_s[:n], test.values[:n]))
    for mode in ("given", "estimated"):
        e = m[mode]
        assert set(e) == set(STAGES)
        assert e["prior"] >= e["1/2"] >= e["whole"] >= 0.0, (mode, e)
        assert e["whole"] < 0.5  # conditioned on the whole noise-free motion: within a few millimetres
    s = summarise_paper_protocol({"multiple-tasks": [m, m], "obstacles": []})
    assert list(s["presets"]) == ["multiple-tasks"]
    assert s["presets"]["multiple-tasks"]["n_motions"] == 2 and s["presets"]["multiple-tasks"]["paper_half_cm"] == 0.5
    assert s["presets"]["multiple-tasks"]["given"]["1/2"] == pytest.approx(m["given"]["1/2"])
