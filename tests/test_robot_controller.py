"""The PlaCo whole-body controller: reaches what is reachable, degrades gracefully on what is not."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

pytest.importorskip("placo")

from scipy.spatial import ConvexHull  # noqa: E402

from robot_station.controller import (  # noqa: E402
    ControllerConfig,
    WholeBodyController,
    polygon_signed_distance,
    project_into_polygon,
    support_polygon,
)
from shared.channels import CHANNEL_INDEX, COMMAND_CHANNELS  # noqa: E402
from shared.errors import ConfigError  # noqa: E402

LH = [CHANNEL_INDEX[n] for n in ("l_hand_x", "l_hand_y", "l_hand_z")]
RH = [CHANNEL_INDEX[n] for n in ("r_hand_x", "r_hand_y", "r_hand_z")]


def _run(c: WholeBodyController, ref: np.ndarray, n: int):
    out = None
    for _ in range(n):
        out = c.step(ref)
    return out


def _reachable_reference(dx: np.ndarray) -> np.ndarray:
    """A full reference the robot can reach: what a hands-only solve reached when asked to move the right hand."""
    gen = WholeBodyController(ControllerConfig(joint_weight=0.01, regularization=1e-3))
    ref = gen.current_reference()
    ref[RH] = ref[RH] + dx
    _run(gen, ref, 200)
    return gen.current_reference()


def test_a_reachable_target_is_reached_with_feet_fixed_and_com_inside():
    target = _reachable_reference(np.array([0.06, -0.04, 0.05]))  # 9 cm from the start
    c = WholeBodyController()
    start = c.current_reference()[RH]
    assert np.linalg.norm(target[RH] - start) > 0.05
    out = _run(c, target, 150)
    assert out.error("r_hand").unit == "mm"
    assert out.error("r_hand").value < 0.5
    np.testing.assert_allclose(out.r_hand, target[RH], atol=5e-4)
    np.testing.assert_allclose(out.l_hand, target[LH], atol=5e-4)
    assert out.error("l_foot").value < 0.1 and out.error("r_foot").value < 0.1
    assert out.com_margin_m >= c.config.com_margin_m - 1e-3
    assert np.all(out.q >= c.lower - 1e-6) and np.all(out.q <= c.upper + 1e-6)


def test_conflicting_joint_references_cost_the_hands_only_millimetres():
    """Hand targets moved while the joint channels stay at the start: the hand tasks dominate (soft priorities)."""
    c = WholeBodyController()
    ref = c.current_reference()
    ref[RH] = ref[RH] + np.array([0.06, -0.04, 0.05])
    out = _run(c, ref, 150)
    assert out.error("r_hand").value < 3.0
    assert out.error("r_elbow").unit == "rad" and out.error("r_elbow").value > 0.01  # the joint gave way


def test_an_unreachable_target_degrades_gracefully():
    """Far beyond the arm: no exception, finite output, the hand gets as close as it can, limits and balance hold."""
    c = WholeBodyController()
    ref = c.current_reference()
    start = ref[RH].copy()
    target = np.array([0.85, -0.6, 1.3])
    ref[RH] = target
    ref[CHANNEL_INDEX["com_x"]] = 0.3  # also asks for a CoM outside the feet
    out = _run(c, ref, 300)
    err = out.error("r_hand").value
    assert np.isfinite(err) and err > 300.0  # reported, in mm
    assert np.linalg.norm(out.r_hand - target) < np.linalg.norm(start - target) - 0.1  # it moved towards it
    assert out.com_margin_m >= c.config.com_margin_m - 1e-3  # the CoM stayed inside, with the margin
    assert out.error("l_foot").value < 2.0 and out.error("r_foot").value < 2.0
    assert np.all(out.q >= c.lower - 1e-6) and np.all(out.q <= c.upper + 1e-6)
    assert out.reference[CHANNEL_INDEX["com_x"]] < 0.11  # the CoM reference was clamped into the polygon


def test_joint_references_beyond_the_robot_limits_are_clamped():
    c = WholeBodyController()
    ref = c.current_reference()
    for ch in COMMAND_CHANNELS:
        if ch.kind == "joint":
            ref[CHANNEL_INDEX[ch.name]] = ch.upper  # plausible on the wire, beyond the robot's limit
    out = _run(c, ref, 50)
    for ch in COMMAND_CHANNELS:
        if ch.kind == "joint":
            assert out.reference[CHANNEL_INDEX[ch.name]] == pytest.approx(ch.robot_upper)
    assert np.all(out.q <= c.upper + 1e-6)


def test_config_rejects_bad_values_naming_the_field():
    with pytest.raises(ConfigError, match="com_margin_m"):
        ControllerConfig(com_margin_m=0.2)
    with pytest.raises(ConfigError, match="stance"):
        ControllerConfig(stance={"not_a_joint": 0.0})


def test_support_polygon_matches_scipy_convex_hull():
    c = WholeBodyController()
    poly = c.polygon
    hull = ConvexHull(poly)
    # our hull is convex and counter-clockwise: scipy's hull of it keeps every area, and every vertex is on it
    assert hull.volume == pytest.approx(ConvexHull(np.vstack([poly, poly * 0.5])).volume)
    signed_area = 0.5 * np.sum(poly[:, 0] * np.roll(poly[:, 1], -1) - np.roll(poly[:, 0], -1) * poly[:, 1])
    assert signed_area == pytest.approx(hull.volume)
    # the soles are 0.16 m long and the feet 0.14 m apart (centre to centre) with 0.072 m wide soles
    assert poly[:, 0].max() - poly[:, 0].min() == pytest.approx(0.16, abs=2e-3)
    assert poly[:, 1].max() - poly[:, 1].min() == pytest.approx(0.14 + 0.072 + 0.01, abs=0.02)
    T = np.eye(4)
    both = support_polygon(T, T)  # both sole frames at the origin: the union of the two sole rectangles
    assert ConvexHull(both).volume == pytest.approx(0.16 * 0.082)  # 2-D "volume" is the area [m^2]


@settings(max_examples=60, deadline=None)
@given(x=st.floats(-0.5, 0.5), y=st.floats(-0.5, 0.5), margin=st.floats(0.0, 0.03))
def test_projection_into_the_shrunk_polygon(x, y, margin):
    """The projected point is inside with the margin; a point already inside is unchanged."""
    square = np.array([[-0.1, -0.1], [0.1, -0.1], [0.1, 0.1], [-0.1, 0.1]])
    p = np.array([x, y])
    q = project_into_polygon(square, p, margin)
    assert polygon_signed_distance(square, q) >= margin - 1e-6
    if polygon_signed_distance(square, p) >= margin:
        np.testing.assert_allclose(q, p)
    else:
        # analytic answer for a square: clip each coordinate into the shrunk square
        np.testing.assert_allclose(q, np.clip(p, -0.1 + margin, 0.1 - margin), atol=1e-6)


def test_signed_distance_of_a_square_is_analytic():
    square = np.array([[-0.1, -0.1], [0.1, -0.1], [0.1, 0.1], [-0.1, 0.1]])
    assert polygon_signed_distance(square, np.array([0.0, 0.0])) == pytest.approx(0.1)
    assert polygon_signed_distance(square, np.array([0.05, 0.0])) == pytest.approx(0.05)
    assert polygon_signed_distance(square, np.array([0.3, 0.0])) == pytest.approx(-0.2)
