"""Blending strategies and fallback: bounds, monotonicity, continuity at every switch."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robot_station.blending import BLEND_STRATEGIES, BlendConfig, Blender, blend_strategy, fallback_reason, sigmoid_blend
from shared.errors import ConfigError

MS = 1_000_000


@pytest.mark.parametrize("name", list(BLEND_STRATEGIES))
def test_every_strategy_goes_from_0_to_1_monotonically(name: str) -> None:
    f = blend_strategy(name)
    x = np.linspace(-0.5, 1.5, 2001)
    b = np.array([f(float(v)) for v in x])
    assert b[0] == 0.0 and b[-1] == 1.0
    assert np.all(np.diff(b) >= -1e-15)
    assert np.all((b >= 0) & (b <= 1))


def test_sigmoid_is_the_method_formula_rescaled() -> None:
    raw = lambda x: 1.0 / (1.0 + 4.0 * math.exp(-18.0 * (x - 0.2)))  # noqa: E731
    for x in (0.0, 0.1, 0.2, 0.44, 0.7, 1.0):
        assert sigmoid_blend(x) == pytest.approx((raw(x) - raw(0)) / (raw(1) - raw(0)), abs=1e-15)
    # reaches 0.95 near x = 0.44 (solve 4 exp(-18 (x - 0.2)) = 1/0.95 - 1)
    x95 = 0.2 - math.log((1 / 0.95 - 1) / 4) / 18
    assert sigmoid_blend(x95 - 0.01) < 0.95 < sigmoid_blend(x95 + 0.01)


def test_unknown_strategy_lists_the_valid_ones() -> None:
    with pytest.raises(ConfigError, match="sigmoid"):
        BlendConfig(strategy="cosine")


def test_fallback_reasons_in_priority_order() -> None:
    c = BlendConfig(min_confidence=0.6, novelty_threshold=1.0)
    ok = dict(recognized=True, compensated=True, confidence=0.9, novelty=0.2, diverged=False)
    assert fallback_reason(c, **ok) == ""
    assert fallback_reason(c, **{**ok, "recognized": False}) == "not_recognized"
    assert fallback_reason(c, **{**ok, "compensated": False}) == "uncompensated"
    assert fallback_reason(c, **{**ok, "confidence": 0.5}) == "confidence"
    assert fallback_reason(c, **{**ok, "confidence": float("nan")}) == "confidence"
    assert fallback_reason(c, **{**ok, "novelty": 1.2}) == "novelty"
    assert fallback_reason(c, **{**ok, "novelty": float("nan")}) == ""
    assert fallback_reason(c, **{**ok, "diverged": True}) == "divergence"


def test_blender_transition_fallback_and_resume_are_continuous() -> None:
    c = BlendConfig(strategy="linear", transition_s=1.0, fallback_s=0.5)
    b = Blender(c)
    betas = []
    engage = [False] * 50 + [True] * 60 + [False] * 20 + [True] * 200  # 10 ms ticks
    for k, e in enumerate(engage):
        betas.append(b.step(k * 10 * MS, engage=e))
    betas = np.array(betas)
    assert np.all(betas[:50] == 0)
    # linear over 1 s: +0.01 per tick while engaged, -0.02 per tick in fallback: never a jump
    assert np.max(np.abs(np.diff(betas))) <= 0.02 + 1e-12
    assert betas[109] == pytest.approx(0.59)
    assert betas[129] == pytest.approx(0.59 - 0.4)
    assert betas[-1] == 1.0
    # the resumed transition starts from where the fallback left beta
    assert betas[130] >= betas[129]


def test_std_gate_is_one_below_full_zero_above_zero_and_monotone() -> None:
    from robot_station.blending import std_gate

    g = (0.02, 0.06)
    s = np.linspace(0.0, 0.1, 1001)
    v = np.array([std_gate(float(x), g) for x in s])
    assert np.all(v[s <= 0.02] == 1.0) and np.all(v[s >= 0.06] == 0.0)
    assert np.all(np.diff(v) <= 1e-15)
    assert std_gate(0.04, g) == pytest.approx(0.5)  # smoothstep is symmetric about the middle
    assert std_gate(None, g) == 0.0 and std_gate(float("nan"), g) == 0.0


def test_beta_stays_under_the_std_gate_and_never_jumps_when_the_std_does() -> None:
    """beta <= the gate's bound once it has had time to follow it, and |d beta| <= 1 / fallback_s per second
    plus the schedule's own rise even when the predicted std jumps between ticks (a re-recognition)."""
    c = BlendConfig(strategy="linear", transition_s=0.5, fallback_s=0.5, std_gate_m=(0.02, 0.06))
    b = Blender(c)
    rng = np.random.default_rng(3)
    std = np.repeat(rng.choice([0.01, 0.03, 0.05, 0.08, np.nan], size=40), 25)  # jumps every 0.25 s
    betas = np.array([b.step(k * 10 * MS, engage=True, std_m=float(s)) for k, s in enumerate(std)])
    steps = np.abs(np.diff(betas))
    assert np.max(steps) <= 0.01 / 0.5 + 0.01 / 0.5 + 1e-12  # cap rate + linear schedule rate, per 10 ms
    # 0.25 s after each change the cap has moved by up to 0.5: wherever the gate is 0, beta is at most 0.5
    from robot_station.blending import std_gate

    gate = np.array([std_gate(float(s), c.std_gate_m) for s in std])
    settled = np.r_[False, np.all([np.roll(gate, k)[1:] == gate[1:] for k in range(1, 25)], axis=0)]
    assert np.all(betas[settled & (gate == 0.0)] <= 0.5 + 1e-9)
    assert betas[std == 0.01].max() > 0.9  # a confident prediction is used fully


def test_smoothstep_fallback_reaches_zero_in_fallback_s_with_a_continuous_rate() -> None:
    c = BlendConfig(strategy="linear", transition_s=0.2, fallback_s=0.5, fallback_profile="smoothstep")
    b = Blender(c)
    engage = [True] * 40 + [False] * 80
    betas = np.array([b.step(k * 10 * MS, engage=e) for k, e in enumerate(engage)])
    assert betas[39] == 1.0
    fall = betas[40:]  # the first fallback tick is x = 0 of the ramp
    assert fall[50] == pytest.approx(0.0, abs=1e-12) and np.all(fall[50:] == 0.0)
    assert np.all(np.diff(fall) <= 1e-15)
    rate = np.diff(fall) / 0.01
    # minimum jerk: the rate starts and ends near 0 (a linear ramp would start at -2 /s at once) and its
    # peak is 15/8 of the mean rate
    assert abs(rate[0]) < 0.05 and abs(rate[49]) < 0.05
    assert np.min(rate) == pytest.approx(-15 / 8 / 0.5, rel=0.02)
    # and its change per tick is bounded (a continuous rate): no velocity step in the blended reference
    assert np.max(np.abs(np.diff(rate))) < 0.3


def test_bad_gate_and_profile_are_rejected() -> None:
    with pytest.raises(ConfigError, match="std_gate_m"):
        BlendConfig(std_gate_m=(0.05, 0.02))
    with pytest.raises(ConfigError, match="fallback_profile"):
        BlendConfig(fallback_profile="cubic")  # type: ignore[arg-type]
