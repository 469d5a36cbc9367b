"""The operator station on a live MVN input (real loop, real Zenoh session, real UDP): it commands while
datagrams arrive, sends nothing while they stop (the robot's watchdog then stops the robot), resumes when they
come back, and garbage on the port is dropped without stopping it."""

from __future__ import annotations

import socket
import threading
import time

import numpy as np
import pytest

from lab.mvn_send import datagram_schedule, human_session
from operator_station.humans import generate_dataset
from operator_station.inputs.mvn import MvnSource
from operator_station.station import OperatorStationConfig, run
from shared.transport import TransportConfig


@pytest.mark.slow
def test_station_stops_sending_while_the_input_is_stale_and_resumes():
    ds = generate_dataset("multiple-tasks", 0, tasks=("BottleTable",))
    t, v = human_session([ds.human[ds.test[0].name]], rest_s=1.0, lead_in_s=0.5, tail_s=0.5)
    src = MvnSource(0)
    sent: list[int] = []
    stop = threading.Event()

    def feed() -> None:
        sched = datagram_schedule(t, v, rate_hz=60.0, loop=True)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            t0 = time.monotonic()
            for k, (ts, data) in enumerate(sched):
                if stop.is_set():
                    return
                time.sleep(max(0.0, t0 + ts - time.monotonic()))
                if 1.5 <= ts < 3.0:  # the suit goes silent for 1.5 s, except for garbage
                    if k % 10 == 0:
                        s.sendto(b"MXTP02" + bytes(40), (src.host, src.port))
                    continue
                s.sendto(data, (src.host, src.port))

    cfg = OperatorStationConfig(transport=TransportConfig(mode="peer"), robot_id="livetest", robot_wait_s=0.0,
                                warmup_s=0.0)  # fmt: skip
    feeder = threading.Thread(target=feed, daemon=True)
    with src:
        feeder.start()
        stats = run(cfg, src, duration_s=4.5, on_command=lambda c: sent.append(time.monotonic_ns()))
        stop.set()
        feeder.join(2.0)
        counts = src.stats()
    gaps_ms = np.diff(np.array(sent)) * 1e-6
    # one gap of about the silence minus the 0.25 s staleness, every other command 10 ms apart
    assert 1000 < gaps_ms.max() < 1600, gaps_ms.max()
    assert np.count_nonzero(gaps_ms > 100) == 1
    assert stats["ticks_without_sample"] >= 100
    assert sum(counts["rejected"].values()) >= 5 and counts["accepted"] > 150, counts
    assert stats["commands_sent"] == len(sent) > 250
