"""Play an input source in real time: poll it at 100 Hz on the operator's clock and hand each command on.

This is the thin loop between a source (:class:`operator_station.inputs.base.InputSource`) and whatever
sends the commands (the operator station's network loop): every tick of a :class:`Pacer` it asks the source
for the command at the tick's deadline and calls ``send(t_ns, values)`` with that operator-clock stamp.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from operator_station.inputs.base import InputSource
from operator_station.inputs.pacer import NowNs, Pacer, PacerStats

__all__ = ["play_source"]


def play_source(
    source: InputSource,
    clock: NowNs,
    send: Callable[[int, np.ndarray], None],
    *,
    rate_hz: float = 100.0,
    duration_s: float | None = None,
    t0_ns: int | None = None,
    pacer: Pacer | None = None,
) -> PacerStats:
    """Poll ``source`` at ``rate_hz`` and call ``send(t_ns, values)`` for each command it produces.

    Args:
        source: the input source (started here at ``t0_ns``).
        clock: the operator's clock (``now_ns()`` [ns]).
        send: receives the operator-clock stamp of the command [ns] (the tick's deadline, i.e. the time the
            command is meant for) and the command, shape (20,), in CHANNEL_NAMES order (m, rad).
        rate_hz: polling rate [Hz].
        duration_s: stop after this long [s] even if the source goes on.
        t0_ns: operator time of the first tick and of the source's start (default: now).
        pacer: a pacer to use instead of ``Pacer(clock, rate_hz)`` (e.g. with an injected sleep).

    Returns:
        The pacer's statistics (ticks, missed ticks, lateness).
    """
    p = pacer or Pacer(clock, rate_hz)
    start = clock.now_ns() if t0_ns is None else int(t0_ns)
    source.start(start)

    def tick(_k: int, deadline_ns: int) -> bool:
        v = source.sample(deadline_ns)
        if v is not None:
            send(deadline_ns, v)
        return not source.finished

    return p.run(tick, duration_s=duration_s, t0_ns=start)
