"""The shipped profile with a jittery return path (shared/profiles/paper_jittery_return.json): what it holds, and
that the operator's playout latency chosen on its backward delays leaves under 1 % of frames late."""

from __future__ import annotations

import numpy as np

from operator_station.playout_latency import PlayoutLatencyConfig, PlayoutLatencySelector
from shared.delay_profiles import PROFILE_DIR, NormalDelay, load_profile, profile_from_json

MS = 1_000_000


def test_profile_is_the_papers_forward_path_with_a_normal_30_ms_return_path() -> None:
    p = load_profile("paper_jittery_return")
    assert p.name == "paper_jittery_return"
    assert isinstance(p.forward.delay, NormalDelay) and (p.forward.delay.mean_ms, p.forward.delay.std_ms) == (750.0, 100.0)
    assert isinstance(p.backward.delay, NormalDelay) and (p.backward.delay.mean_ms, p.backward.delay.std_ms) == (750.0, 30.0)
    assert p.forward.reorder == p.backward.reorder == "independent"
    assert p.round_trip_mean_ms == 1500.0
    # the file is what the loader read (no key ignored, the same again through JSON)
    shipped = (PROFILE_DIR / "paper_jittery_return.json").read_text()
    assert profile_from_json(shipped).to_dict() == p.to_dict() == profile_from_json(p.to_json()).to_dict()


def test_latency_chosen_on_its_backward_delays_keeps_late_frames_under_one_percent() -> None:
    """Two 30 Hz cameras; L chosen by the operator's default rule after the clock converged, from the delays the
    profile's own sampler draws; then 60 000 later frames: the late fraction, over 20 seeds, stays < 1 % (the
    mean far below), and L stays a few sigma above the mean, not a blanket second."""
    p = load_profile("paper_jittery_return").backward.delay
    theta_ns = 3_200 * MS
    late_fractions, latencies = [], []
    for seed in range(20):
        rng = np.random.default_rng(seed)
        sel = PlayoutLatencySelector(PlayoutLatencyConfig())
        choice = None
        k = 0
        while choice is None:
            t_capture = k * 16_666_667  # two cameras interleaved
            d_ns = int(p.sample_ms(rng, 1)[0] * MS)
            choice = sel.observe(t_arrival_ns=t_capture + theta_ns + d_ns, t_capture_ns=t_capture, theta_ns=theta_ns,
                                 theta_std_ns=2 * MS, converged=True)  # fmt: skip
            k += 1
        later = p.sample_ms(rng, 60_000) * MS
        late_fractions.append(float(np.mean(later > choice.latency_ns)))
        latencies.append(choice.latency_ns)
    assert max(late_fractions) < 0.01
    assert float(np.mean(late_fractions)) < 0.001
    assert 750 * MS + 2 * 30 * MS < min(latencies) and max(latencies) < 750 * MS + 10 * 30 * MS
