"""The operator's view: every camera side by side with an information band underneath.

Each camera's newest JPEG is decoded (cv2, BGR) into a tile of a fixed size; the tiles are placed left to right
in the configured camera order, and a band below them carries the overlay: round trip, recognised task, blend
weight, current sync error, playout latency and the jitter buffer's late/freeze counts. A tile whose stream is
frozen (the next frame was missing at its playout time) is marked "FROZEN"; a camera not seen yet is a grey
tile. The output size is fixed (and even, as H.264 needs) whatever the input sizes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

import cv2
import numpy as np

from shared.errors import ConfigError, DecodeError

__all__ = ["OverlayInfo", "ViewCompositorConfig", "ViewCompositor", "decode_jpeg"]


@dataclass(frozen=True)
class OverlayInfo:
    """What the overlay shows (None: unknown yet, shown as "-").

    Attributes:
        round_trip_s: round trip tau_f + tau_b_hat [s].
        task: the recognised task name.
        blend_weight: beta of the blending, 0 = delayed command, 1 = prediction [-].
        sync_error_cm: current sync error (operator side) [cm].
        playout_latency_ms: the fixed playout latency L = tau_b_hat [ms].
        late_dropped: frames dropped as late so far.
        freezes: freeze episodes so far.
        mode: the robot's mode in the frame on screen ("delayed", "compensated", ...).
    """

    round_trip_s: float | None = None
    task: str | None = None
    blend_weight: float | None = None
    sync_error_cm: float | None = None
    playout_latency_ms: float | None = None
    late_dropped: int | None = None
    freezes: int | None = None
    mode: str | None = None

    def lines(self) -> tuple[str, str]:
        """The two text lines of the band."""

        def num(x: float | None, fmt: str) -> str:
            return "-" if x is None or not math.isfinite(x) else format(x, fmt)

        first = (
            f"RTT {num(self.round_trip_s, '.2f')} s   task {self.task or '-'}   "
            f"blend {num(self.blend_weight, '.2f')}   sync error {num(self.sync_error_cm, '.1f')} cm"
        )
        second = (
            f"L {num(self.playout_latency_ms, '.0f')} ms   late {'-' if self.late_dropped is None else self.late_dropped}"
            f"   freezes {'-' if self.freezes is None else self.freezes}   mode {self.mode or '-'}"
        )
        return first, second


@dataclass(frozen=True)
class ViewCompositorConfig:
    """Layout of the view.

    Attributes:
        cameras: cameras, left to right.
        tile_width_px, tile_height_px: size of each camera tile [px] (frames are resized to it).
        band_height_px: height of the overlay band under the tiles [px].
        font_scale: OpenCV Hershey font scale of the overlay [-].
    """

    cameras: tuple[str, ...] = ("head", "external")
    tile_width_px: int = 320
    tile_height_px: int = 240
    band_height_px: int = 48
    font_scale: float = 0.45

    def __post_init__(self) -> None:
        if not self.cameras or len(set(self.cameras)) != len(self.cameras):
            raise ConfigError(f"cameras={self.cameras!r} must be a non-empty tuple of distinct names")
        for name in ("tile_width_px", "tile_height_px", "band_height_px"):
            v = getattr(self, name)
            if not 2 <= v <= 4096 or v % 2:
                raise ConfigError(f"{name}={v!r} must be an even number of pixels in [2, 4096] (H.264 needs even sizes)")
        if not 0.1 <= self.font_scale <= 5.0:
            raise ConfigError(f"font_scale={self.font_scale!r} must be in [0.1, 5]")

    @property
    def size_px(self) -> tuple[int, int]:
        """(width, height) of the composed view [px]."""
        return self.tile_width_px * len(self.cameras), self.tile_height_px + self.band_height_px


def decode_jpeg(jpeg: bytes) -> np.ndarray:
    """Decode JPEG bytes to a BGR image, shape (h, w, 3) uint8; raises DecodeError(reason="not_jpeg")."""
    img = cv2.imdecode(np.frombuffer(jpeg, dtype=np.uint8), cv2.IMREAD_COLOR)
    if img is None:
        raise DecodeError(f"JPEG of {len(jpeg)} bytes could not be decoded", reason="not_jpeg")
    return img


class ViewCompositor:
    """Keeps each camera's newest tile and composes the view (not thread-safe; one owner thread)."""

    def __init__(self, cfg: ViewCompositorConfig | None = None) -> None:
        self.cfg = cfg or ViewCompositorConfig()
        w, h = self.cfg.tile_width_px, self.cfg.tile_height_px
        self._tiles: dict[str, np.ndarray] = {c: np.full((h, w, 3), 64, np.uint8) for c in self.cfg.cameras}
        self._seen: set[str] = set()
        self.decode_errors = 0

    def update(self, camera: str, jpeg: bytes) -> bool:
        """Decode a new frame of ``camera`` into its tile; False (and counted) if it cannot be decoded."""
        if camera not in self._tiles:
            raise ConfigError(f"camera {camera!r} is not in the view; cameras: {list(self.cfg.cameras)}")
        try:
            img = decode_jpeg(jpeg)
        except DecodeError:
            self.decode_errors += 1
            return False
        w, h = self.cfg.tile_width_px, self.cfg.tile_height_px
        if img.shape[1] != w or img.shape[0] != h:
            img = cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA)
        self._tiles[camera] = img
        self._seen.add(camera)
        return True

    def tile(self, camera: str) -> np.ndarray:
        """The current tile of ``camera`` (a read-only view), shape (tile_height_px, tile_width_px, 3)."""
        t = self._tiles[camera].view()
        t.setflags(write=False)
        return t

    def compose(self, overlay: OverlayInfo, frozen: Mapping[str, bool] | None = None) -> np.ndarray:
        """The view as a new BGR image, shape (tile_height_px + band_height_px, n_cameras * tile_width_px, 3)."""
        cfg = self.cfg
        w_total, h_total = cfg.size_px
        out = np.zeros((h_total, w_total, 3), np.uint8)
        font = cv2.FONT_HERSHEY_SIMPLEX
        for i, cam in enumerate(cfg.cameras):
            x0 = i * cfg.tile_width_px
            out[: cfg.tile_height_px, x0 : x0 + cfg.tile_width_px] = self._tiles[cam]
            label = cam if cam in self._seen else f"{cam}: no video yet"
            cv2.putText(out, label, (x0 + 6, 16), font, cfg.font_scale, (255, 255, 255), 1, cv2.LINE_AA)
            if frozen and frozen.get(cam):
                cv2.putText(out, "FROZEN", (x0 + 6, 34), font, cfg.font_scale, (0, 0, 255), 1, cv2.LINE_AA)
        band = out[cfg.tile_height_px :]
        band[:] = (32, 32, 32)
        first, second = overlay.lines()
        line_h = cfg.band_height_px // 2
        cv2.putText(band, first, (6, line_h - 7), font, cfg.font_scale, (255, 255, 255), 1, cv2.LINE_AA)
        cv2.putText(band, second, (6, 2 * line_h - 7), font, cfg.font_scale, (200, 200, 200), 1, cv2.LINE_AA)
        return out
