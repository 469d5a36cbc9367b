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
