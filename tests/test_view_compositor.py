"""The operator's view: both cameras side by side, overlay band, freeze marks."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from operator_station.view_compositor import OverlayInfo, ViewCompositor, ViewCompositorConfig, decode_jpeg
from shared.errors import ConfigError, DecodeError


def _jpeg(img: np.ndarray, quality: int = 95) -> bytes:
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, quality])
    assert ok
    return buf.tobytes()


def _scene(color: tuple[int, int, int], w: int = 320, h: int = 240) -> np.ndarray:
    img = np.zeros((h, w, 3), np.uint8)
    img[:] = color
    cv2.circle(img, (w // 2, h // 2), 30, (255, 255, 255), -1)
    return img


def test_tiles_are_the_decoded_frames_side_by_side():
    cfg = ViewCompositorConfig(cameras=("head", "external"))
    comp = ViewCompositor(cfg)
    head, ext = _scene((200, 40, 40)), _scene((40, 200, 40))
    assert comp.update("head", _jpeg(head)) and comp.update("external", _jpeg(ext))
    out = comp.compose(OverlayInfo())
    assert out.shape == (240 + 48, 640, 3) and out.dtype == np.uint8
    assert (out.shape[1], out.shape[0]) == cfg.size_px
    # below the label line each tile is its camera's image, up to JPEG error (independent decode as oracle)
    ref = np.concatenate([decode_jpeg(_jpeg(head)), decode_jpeg(_jpeg(ext))], axis=1)
    np.testing.assert_array_equal(out[40:240], ref[40:240])


def test_frames_of_another_size_are_resized_to_the_tile():
    comp = ViewCompositor(ViewCompositorConfig(cameras=("head",), tile_width_px=160, tile_height_px=120))
    assert comp.update("head", _jpeg(_scene((10, 20, 250), 640, 480)))
    assert comp.tile("head").shape == (120, 160, 3)
    assert not comp.tile("head").flags.writeable
    assert comp.compose(OverlayInfo()).shape == (168, 160, 3)


def test_overlay_text_is_drawn_in_the_band_and_changes_with_the_values():
    comp = ViewCompositor()
    a = comp.compose(OverlayInfo())
    b = comp.compose(OverlayInfo(round_trip_s=1.5, task="BottleTable", blend_weight=0.8, sync_error_cm=1.2,
                                 playout_latency_ms=780.0, late_dropped=0, freezes=1, mode="compensated"))
    assert not np.array_equal(a[240:], b[240:]), "overlay band must show the values"
    np.testing.assert_array_equal(a[:240], b[:240])
    first, second = OverlayInfo(round_trip_s=1.5, task="BottleTable", blend_weight=0.8, sync_error_cm=1.23).lines()
    assert "RTT 1.50 s" in first and "BottleTable" in first and "blend 0.80" in first and "1.2 cm" in first
    assert "L - ms" in second


def test_frozen_tile_is_marked_and_bad_jpeg_counted():
    comp = ViewCompositor()
    comp.update("head", _jpeg(_scene((90, 90, 90))))
    plain = comp.compose(OverlayInfo())
    frozen = comp.compose(OverlayInfo(), frozen={"head": True})
    diff = np.any(plain != frozen, axis=2)
    ys, xs = np.nonzero(diff)
    assert xs.size and xs.max() < 320 and ys.max() < 60, "FROZEN mark belongs in the head tile's corner"
    assert comp.update("head", b"\xff\xd8 not really a jpeg") is False
    assert comp.decode_errors == 1
    with pytest.raises(DecodeError):
        decode_jpeg(b"garbage")
    with pytest.raises(ConfigError, match="cameras"):
        comp.update("left_eye", _jpeg(_scene((0, 0, 0))))


def test_config_rejects_odd_sizes():
    with pytest.raises(ConfigError, match="even"):
        ViewCompositorConfig(tile_width_px=321)
