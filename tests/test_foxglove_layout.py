"""The Foxglove layout shipped in docs/ is the one lab/foxglove_layout.py builds, and everything it shows is in a
recording: its image topics are camera channels the recorder writes, and each plot path resolves to a number in
a recorded /hands message."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from lab.foxglove_layout import CAMERAS, layout_json
from shared.session_recorder import SessionRecorder, read_session

ROOT = Path(__file__).resolve().parents[1]


def _walk(node: Any) -> Iterator[dict]:
    if isinstance(node, dict):
        yield node
        for v in node.values():
            yield from _walk(v)
    elif isinstance(node, list):
        for v in node:
            yield from _walk(v)


def test_the_layout_in_docs_is_the_generated_one() -> None:
    assert (ROOT / "docs" / "foxglove_layout.json").read_text() == layout_json(), \
        "regenerate it: python -m lab.foxglove_layout docs/foxglove_layout.json"


def test_every_topic_and_plot_path_of_the_layout_is_in_a_recording(tmp_path: Path) -> None:
    layout = json.loads(layout_json())
    with SessionRecorder(tmp_path / "s.mcap") as rec:
        for cam in CAMERAS:
            rec.write_jpeg(cam, 1, b"\xff\xd8\xff\xd9", t_capture_ns=1, seq=0)
        rng = np.random.default_rng(0)
        rec.write_hands(2, 2, l_hand=rng.normal(size=3), r_hand=rng.normal(size=3), l_hand_ref=rng.normal(size=3),
                        r_hand_ref=rng.normal(size=3))  # fmt: skip
    s = read_session(tmp_path / "s.mcap")
    nodes = list(_walk(layout))
    images = [n["imageTopic"] for n in nodes if "imageTopic" in n]
    assert sorted(images) == sorted(f"/video/{c}" for c in CAMERAS)
    assert all(t[len("/video/"):] in s.frames for t in images)
    paths = [n["value"] for n in nodes if n.get("value", "").startswith("/")]
    assert len(paths) == 14  # 2 hands x 3 axes x (hand, reference) + 2 errors
    hands = s.first("/hands")
    for path in paths:
        topic, *fields = path.split(".")
        assert topic == "/hands", path
        v: Any = hands
        for f in fields:
            v = v[f]
        assert isinstance(v, float), path
    three_d = [n for n in nodes if n.get("panelType") == "ThreeDee"]
    assert len(three_d) == 1 and three_d[0]["config"]["followTf"] == "world"
