"""``teleop record --input bvh:FILE`` as a real process: a hand-written BVH performer reaching twice (and going
back to rest in between) gives two demonstrations; the returns are not recorded."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from operator_station.retargeting import HUMAN_CHANNELS
from shared.dataset import load_dataset
from shared.min_jerk import min_jerk_profile


def _reaches_bvh() -> str:
    from lab.bench_input import _bvh_text

    fps = 60
    profile = [np.zeros(2 * fps)]  # rest
    for _ in range(2):
        profile += [-90.0 * min_jerk_profile(np.linspace(0, 1, int(1.5 * fps))), np.full(3 * fps, -90.0),
                    -90.0 + 90.0 * min_jerk_profile(np.linspace(0, 1, int(1.5 * fps))), np.zeros(3 * fps)]  # fmt: skip
    flex = np.concatenate(profile)
    text = _bvh_text(len(flex), 1.0 / fps)
    head, motion = text.split("MOTION\n")
    lines = motion.splitlines()
    rows = []
    for k, row in enumerate(lines[2:]):
        v = row.split()
        v[6 + 3 * 4 + 1] = f"{flex[k]:.4f}"  # LeftElbow Xrotation: the left forearm swings forward
        v[6 + 3 * 7 + 1] = "0"  # the right arm stays down
        rows.append(" ".join(v))
    return head + "MOTION\n" + "\n".join(lines[:2] + rows) + "\n"


@pytest.mark.slow
def test_record_from_a_bvh_file(tmp_path):
    f = tmp_path / "reaches.bvh"
    f.write_text(_reaches_bvh())
    out = tmp_path / "demos"
    p = subprocess.run([sys.executable, "-m", "lab.cli", "record", "--task", "Reach", "--input", f"bvh:{f}", "--out",
                        str(out), "--demos", "2", "--robot-wait-s", "0", "--live-view", "none", "--duration-s", "60"],
                       capture_output=True, text=True, timeout=120)  # fmt: skip
    assert p.returncode == 0, p.stdout + p.stderr
    assert "2 demonstrations of Reach written" in p.stdout
    ds = load_dataset(out)
    assert [t.name for t in ds.train] == ["Reach_rec0000", "Reach_rec0001"]
    for t in ds.train:
        motion_s = t.meta["motion_end_s"] - t.meta["motion_start_s"]
        assert 1.0 < motion_s < 2.5, motion_s  # the 1.5 s reach, not the 3 s hold nor the return
        assert t.meta["input"] == f"bvh:{f}"
        # the human-space motion is kept too: the left elbow goes from straight to 90 deg during the reach
        h = ds.human[t.name]
        assert h.channels == HUMAN_CHANNELS and h.n_samples == t.n_samples
        elbow = h.column("l_elbow")
        assert elbow[0] == pytest.approx(0.0, abs=1e-3) and elbow.max() == pytest.approx(np.pi / 2, abs=1e-3)
    # a recorded dataset streams again through the simulated suit
    from lab.mvn_send import load_human_motions

    assert [m.name for m in load_human_motions(out)] == ["Reach_rec0000", "Reach_rec0001"]
