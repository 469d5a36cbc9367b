"""The emulator's yielding release (``spin_s``): every message released, none early, in due order, over real
Zenoh sessions on loopback in this process (the emulator between two plain sessions)."""

from __future__ import annotations

import threading
import time

import pytest

from netem.link import NetemLink
from shared.delay_profiles import load_profile
from shared.errors import ConfigError
from shared.keys import Keys
from shared.transport import TransportConfig, free_tcp_port, open_session

KEYS = Keys("spin")


@pytest.mark.slow
@pytest.mark.parametrize("spin_s", [0.0, 0.002])
def test_releases_are_never_early_and_none_is_lost(spin_s: float) -> None:
    ea, eb = f"tcp/127.0.0.1:{free_tcp_port()}", f"tcp/127.0.0.1:{free_tcp_port()}"
    got: list[tuple[int, int]] = []
    lock = threading.Lock()
    profile = load_profile("paper_in_order")  # forward jitter without reordering
    with open_session(TransportConfig(listen=(ea,))) as op_s, open_session(TransportConfig(listen=(eb,))) as rb_s, \
            open_session(TransportConfig(connect=(ea,))) as sender, open_session(TransportConfig(connect=(eb,))) as receiver, \
            NetemLink(op_s, rb_s, KEYS, profile, seed=3, stats_period_s=0, spin_s=spin_s) as emu:  # fmt: skip
        def on(sample) -> None:  # type: ignore[no-untyped-def]
            with lock:
                got.append((int(sample.payload.to_bytes()), time.monotonic_ns()))

        receiver.declare_subscriber(KEYS.command, on)
        time.sleep(1.0)
        sent: dict[int, int] = {}
        for i in range(100):
            sent[i] = time.monotonic_ns()
            sender.put(KEYS.command, str(i).encode())
            time.sleep(0.005)
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline and len(got) < 100:
            time.sleep(0.05)
        st = emu.stats()
    assert len(got) == 100
    # the paper's forward delay is Normal(750, 100) ms: nothing arrives earlier than the profile could make it
    assert min(t - sent[i] for i, t in got) > 250e6
    assert [i for i, _ in got] == sorted(i for i, _ in got)  # in order: the profile keeps the order
    assert st["forward"]["release_error_ms"]["min"] >= 0.0  # never released before due


def test_spin_is_bounded() -> None:
    with pytest.raises(ConfigError):
        NetemLink(None, None, KEYS, load_profile("none"), spin_s=0.5)  # type: ignore[arg-type]
