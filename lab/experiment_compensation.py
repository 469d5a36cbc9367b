"""``teleop experiment compensation``: a thin entry; the experiment lives with the robot station
(:mod:`lab.experiments.compensation`) and is imported only when the command runs."""

from __future__ import annotations

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    from lab.experiments.compensation import main as _main

    return _main(argv)
