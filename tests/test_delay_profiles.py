"""Delay profiles: file round trips, strict parsing, analytic moments against sampling, shipped files."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from shared.delay_profiles import (
    BUILTIN_PROFILES,
    DEFAULT_PROFILE,
    FIG7_RTT_S,
    PROFILE_DIR,
    ConstantDelay,
    ExponentialDelay,
    GilbertElliottLoss,
    LognormalDelay,
    NormalDelay,
    Outage,
    ParetoDelay,
    UniformDelay,
    load_profile,
    profile_from_dict,
    profile_from_json,
    tc_netem_lines,
)
from shared.errors import ConfigError


def test_default_is_the_papers_profile() -> None:
    f, b = DEFAULT_PROFILE.forward.delay, DEFAULT_PROFILE.backward.delay
    assert isinstance(f, NormalDelay) and (f.mean_ms, f.std_ms) == (750.0, 100.0)
    assert isinstance(b, ConstantDelay) and b.delay_ms == 750.0
    assert DEFAULT_PROFILE.forward.reorder == "independent"


@pytest.mark.parametrize("rtt_s", FIG7_RTT_S)
def test_fig7_sweep_matches_the_method(rtt_s: float) -> None:
    p = load_profile(f"fig7_rtt_{int(round(rtt_s * 1000))}ms")
    half = rtt_s * 500.0
    assert p.forward.delay.mean_ms == pytest.approx(half)
    assert p.forward.delay.std_ms == pytest.approx(half * 2 / 15)
    assert p.backward.delay.mean_ms == pytest.approx(half) and p.backward.delay.std_ms == 0.0
    assert p.round_trip_mean_ms == pytest.approx(rtt_s * 1000)


@pytest.mark.parametrize("name", sorted(BUILTIN_PROFILES))
def test_every_builtin_round_trips_through_json_and_is_shipped(name: str) -> None:
    p = BUILTIN_PROFILES[name]
    assert profile_from_json(p.to_json()).to_dict() == p.to_dict()
    shipped = PROFILE_DIR / f"{name}.json"
    assert shipped.is_file(), f"shared/profiles/{name}.json is missing: run `teleop netem profiles --write shared/profiles`"
    assert json.loads(shipped.read_text()) == p.to_dict(), f"{shipped.name} differs from the built-in profile"


@pytest.mark.parametrize(
    "dist",
    [
        ConstantDelay(12.5),
        NormalDelay(750.0, 100.0),
        UniformDelay(10.0, 30.0),
        ExponentialDelay(750.0, 20.0),
        LognormalDelay(700.0, 40.0, 0.8),
        ParetoDelay(100.0, 20.0, 4.5),
    ],
)
def test_analytic_moments_match_sampling(dist) -> None:  # type: ignore[no-untyped-def]
    x = dist.sample_ms(np.random.default_rng(1), 400_000)
    assert np.all(x >= 0)
    assert x.mean() == pytest.approx(dist.mean_ms, abs=0.01 * dist.std_ms + 1e-9 + 0.002 * dist.mean_ms)
    assert x.std() == pytest.approx(dist.std_ms, rel=0.05, abs=1e-9)


def test_gilbert_elliott_stationary_loss() -> None:
    ge = GilbertElliottLoss(p_good_to_bad=0.01, p_bad_to_good=0.3, loss_good=0.0, loss_bad=1.0)
    assert ge.mean_loss == pytest.approx(0.01 / 0.31)


def test_outage_periodic() -> None:
    o = Outage(start_s=10.0, duration_s=2.0, period_s=20.0)
    assert not o.is_down(9.99) and o.is_down(10.0) and o.is_down(11.9) and not o.is_down(12.0)
    assert o.is_down(30.5) and not o.is_down(45.0)


@pytest.mark.parametrize(
    "bad, words",
    [
        ({"name": "x", "forward": {"delay": {"kind": "gamma"}}}, "unknown delay kind"),
        ({"name": "x", "forward": {"delay": {"kind": "normal", "mean": 3}}}, "unknown key"),
        ({"name": "x", "forward": {"delay": {"kind": "normal", "mean_ms": -3, "std_ms": 1}}}, "must be in"),
        ({"name": "x", "forward": {"delay": {"kind": "constant", "delay_ms": float("nan")}}}, "finite"),
        ({"name": "x", "backward": {"reorder": "sometimes"}}, "reorder"),
        ({"name": "x", "backward": {"loss": {"kind": "bernoulli", "p": 1.5}}}, "must be in"),
        ({"name": "x", "sideways": {}}, "unknown key"),
        ({"forward": {}}, "missing 'name'"),
        ({"name": "x", "forward": {"outages": [{"start_s": 1}]}}, "outage"),
        ({"name": "x", "forward": {"bandwidth": {"rate_kbit_s": 0}}}, "rate_kbit_s"),
    ],
)
def test_bad_profiles_are_refused_with_the_field_named(bad: dict, words: str) -> None:
    with pytest.raises(ConfigError, match=words):
        profile_from_dict(bad)


def test_unknown_profile_lists_the_names() -> None:
    with pytest.raises(ConfigError, match="paper"):
        load_profile("no_such_profile")


def test_trace_file_relative_to_profile(tmp_path) -> None:  # type: ignore[no-untyped-def]
    (tmp_path / "measured.txt").write_text("# one-way delays [ms]\n700\n710.5\n\n690 # late\n")
    (tmp_path / "mine.json").write_text(
        json.dumps({"name": "mine", "forward": {"delay": {"kind": "trace", "path": "measured.txt"}}})
    )
    p = load_profile(str(tmp_path / "mine.json"))
    assert p.forward.delay.delays_ms == (700.0, 710.5, 690.0)
    assert p.forward.delay.mean_ms == pytest.approx(700.1666, abs=1e-3)


def test_tc_lines_for_the_paper() -> None:
    lines = tc_netem_lines(DEFAULT_PROFILE, operator_dev="enp1s0", robot_dev="enp2s0")
    assert "tc qdisc replace dev enp1s0 root netem delay 750.000ms 100.000ms distribution normal" in lines
    assert "tc qdisc replace dev enp2s0 root netem delay 750.000ms" in lines


def test_tc_lines_gemodel_order() -> None:
    lines = "\n".join(tc_netem_lines(BUILTIN_PROFILES["lossy"]))
    assert "loss gemodel 0.4082% 20.0000% 100.0000% 0.0000%" in lines


@settings(max_examples=60, deadline=None)
@given(
    mean=st.floats(0, 5000),
    std=st.floats(0, 1000),
    p=st.floats(0, 1),
    dup=st.floats(0, 1),
    reorder=st.sampled_from(["independent", "in_order"]),
)
def test_any_valid_profile_round_trips(mean: float, std: float, p: float, dup: float, reorder: str) -> None:
    d = {
        "name": "h",
        "forward": {"delay": {"kind": "normal", "mean_ms": mean, "std_ms": std}, "loss": {"kind": "bernoulli", "p": p},
                    "duplicate_p": dup, "reorder": reorder},
        "backward": {"delay": {"kind": "uniform", "low_ms": mean, "high_ms": mean + std}},
    }
    p1 = profile_from_dict(d)
    assert profile_from_json(p1.to_json()).to_dict() == p1.to_dict()
