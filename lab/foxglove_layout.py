"""A Foxglove layout for a Prescient session: both cameras, the hands in 3D, and each hand against its reference.

``python -m lab.foxglove_layout OUT.json`` writes it (``docs/foxglove_layout.json`` is its output, kept in sync by
``tests/test_foxglove_layout.py``); in the Foxglove app, import it (*Layouts* -> *Import from file*) after opening
a recording or a live session (``docs/operations.md``). Built with the ``foxglove.layouts`` types of the SDK.

Left: the ``head`` and ``external`` cameras (``/video/<camera>``). Right: the 3D panel in the robot frame
``world`` with the four hand frames of ``/tf``, and three plots from ``/hands``: the right hand's x, y, z
against its reference [m], the left hand's, and both hands' distance to their references [m].
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from shared.foxglove_messages import WORLD_FRAME

__all__ = ["CAMERAS", "session_layout", "layout_json", "main"]

#: the cameras of a session, as the robot station names them
CAMERAS: tuple[str, ...] = ("head", "external")
_COLOURS = {"x": "#e6194b", "y": "#3cb44b", "z": "#4363d8"}


def _hand_plot(fl: Any, hand: str) -> Any:
    """One hand's x, y, z (solid) against its reference (dashed) [m]."""
    paths = []
    for axis, colour in _COLOURS.items():
        paths.append(fl.PlotSeries(value=f"/hands.{hand}.{axis}", label=f"{hand} {axis}", color=colour))
        paths.append(fl.PlotSeries(value=f"/hands.{hand}_ref.{axis}", label=f"{hand}_ref {axis}", color=colour,
                                   line_style="dashed"))  # fmt: skip
    return fl.PlotPanel(title=f"{hand} and its reference [m]", config=fl.PlotConfig(paths=paths))


def session_layout() -> Any:
    """The layout (a ``foxglove.layouts.Layout``; module docstring)."""
    import foxglove.layouts as fl

    cameras = fl.SplitContainer(direction="column", items=[
        fl.SplitItem(content=fl.ImagePanel(title=f"{cam} camera",
                                           config=fl.ImageConfig(image_mode=fl.ImageModeConfig(image_topic=f"/video/{cam}"))))
        for cam in CAMERAS])  # fmt: skip
    errors = fl.PlotPanel(title="hand to reference [m]", config=fl.PlotConfig(paths=[
        fl.PlotSeries(value="/hands.l_error_m", label="left"), fl.PlotSeries(value="/hands.r_error_m", label="right")]))
    three_d = fl.ThreeDeePanel(title="hands (robot frame)", config=fl.ThreeDeeConfig(follow_tf=WORLD_FRAME,
                                                                                      fixed_frame=WORLD_FRAME))
    right = fl.SplitContainer(direction="column", items=[
        fl.SplitItem(proportion=2, content=three_d), fl.SplitItem(content=_hand_plot(fl, "r_hand")),
        fl.SplitItem(content=_hand_plot(fl, "l_hand")), fl.SplitItem(content=errors)])  # fmt: skip
    return fl.Layout(content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=1, content=cameras), fl.SplitItem(proportion=1, content=right)]))


def layout_json() -> str:
    """The layout as the JSON text the app imports (indented, newline-terminated)."""
    return json.dumps(json.loads(session_layout().to_json()), indent=2) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m lab.foxglove_layout",
                                description="write the Foxglove layout of a Prescient session (import it in the app)")
    p.add_argument("out", metavar="OUT.json", help="where to write the layout")
    a = p.parse_args(argv)
    Path(a.out).write_text(layout_json())
    print(a.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
