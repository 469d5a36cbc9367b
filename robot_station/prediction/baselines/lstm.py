"""The paper's LSTM baseline (appendix IV-H; settings in METHOD.md).

One model per scalar channel and per seed: 1 layer, 10 hidden units, data resampled to 10 Hz, input and output
windows both equal to the horizon (a 1 s horizon reads the last 10 samples and writes the next 10), Adam with
lr 1e-3, batch 16, MSE on standardised values. The point ``horizon_s`` ahead is the last output.

Float32 (twice as fast as float64 here). All the (channel, seed) models are independent but are trained together as one batched computation (weights of
shape (G, ...), G = channels x seeds, each with its own initialisation and its own shuffling) because G separate
tiny LSTMs would spend their time in Python overhead. PyTorch is imported here only, so the robot station does
not need it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np
from tqdm import tqdm

from robot_station.prediction.validation import check_observations, check_query_times
from shared.errors import ConfigError, MissingDependencyError, PredictionError
from shared.trajectory import Trajectory

__all__ = ["LstmConfig", "LstmForecaster", "context_windows"]


def _torch():
    try:
        import torch
    except ImportError as e:
        raise MissingDependencyError(
            "the LSTM baseline needs PyTorch (CPU build): pip install 'torch==2.13.0' (the project's `lstm` extra)"
        ) from e
    return torch


@dataclass(frozen=True)
class LstmConfig:
    """Attributes:
    horizon_s: prediction horizon = input window = output window [s].
    rate_hz: rate the data are resampled to (10 Hz in the paper).
    hidden: hidden units of the single LSTM layer (10).
    lr: Adam learning rate (1e-3).
    batch_size: windows per batch (16).
    epochs: passes over the training windows.
    seeds: one replicate per seed (the paper uses 10).
    """

    horizon_s: float = 1.0
    rate_hz: float = 10.0
    hidden: int = 10
    lr: float = 1e-3
    batch_size: int = 16
    epochs: int = 20
    seeds: tuple[int, ...] = tuple(range(10))

    def __post_init__(self) -> None:
        if not (self.horizon_s > 0 and self.rate_hz > 0 and self.lr > 0):
            raise ConfigError("horizon_s, rate_hz and lr must be > 0")
        if self.hidden < 1 or self.batch_size < 1 or self.epochs < 1 or not self.seeds:
            raise ConfigError("hidden, batch_size and epochs must be >= 1 and seeds non-empty")

    @property
    def window(self) -> int:
        """Samples per window, round(horizon_s x rate_hz)."""
        return max(1, int(round(self.horizon_s * self.rate_hz)))


def context_windows(t_s: np.ndarray, values: np.ndarray, t_end_s: np.ndarray, window: int, rate_hz: float) -> np.ndarray:
    """The input windows ending at each time of ``t_end_s``: values at t_end - (window-1-i)/rate_hz, i < window,
    linearly interpolated, held at the first sample before the motion's start. Shape (len(t_end_s), window, C)."""
    offs = (np.arange(window) - (window - 1)) / rate_hz
    tq = np.asarray(t_end_s)[:, None] + offs[None, :]
    return np.stack([np.interp(tq, t_s, values[:, c]) for c in range(values.shape[1])], axis=-1)


@dataclass
class LstmForecaster:
    """Per-scalar LSTMs for every channel of the demos it is fitted on.

    Attributes:
        config: the settings above.
        progress: show a training progress bar.
    """

    config: LstmConfig = field(default_factory=LstmConfig)
    progress: bool = False
    name: str = "lstm"

    def __post_init__(self) -> None:
        self._params: dict[str, Any] | None = None
        self._mean = self._std = None

    # -- the batched model ----------------------------------------------------------------------------------
    def _init_params(self, n_channels: int):
        torch = _torch()
        h, w = self.config.hidden, self.config.window
        k = 1.0 / np.sqrt(h)
        shapes = {"w_ih": (4 * h, 1), "w_hh": (4 * h, h), "b": (4 * h,), "w_out": (w, h), "b_out": (w,)}
        params: dict[str, list[Any]] = {name: [] for name in shapes}
        for seed in self.config.seeds:
            for c in range(n_channels):
                g = torch.Generator().manual_seed(int(seed) * 1000 + c)
                for name, shp in shapes.items():
                    params[name].append((torch.rand(shp, generator=g, dtype=torch.float32) * 2 - 1) * k)
        return {name: torch.stack(v).requires_grad_(True) for name, v in params.items()}

    @staticmethod
    def _forward(p, x):
        """x (G, B, L) standardised inputs -> (G, B, window) standardised outputs."""
        torch = _torch()
        g, b, length = x.shape
        hdim = p["w_hh"].shape[2]
        h = x.new_zeros(g, b, hdim)
        c = x.new_zeros(g, b, hdim)
        for t in range(length):
            gates = x[:, :, t, None] * p["w_ih"][:, None, :, 0] + torch.bmm(h, p["w_hh"].transpose(1, 2)) + p["b"][:, None, :]
            i, f, gg, o = gates.chunk(4, dim=2)
            c = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(gg)
            h = torch.sigmoid(o) * torch.tanh(c)
        return torch.bmm(h, p["w_out"].transpose(1, 2)) + p["b_out"][:, None, :]

    # -- Forecaster interface -------------------------------------------------------------------------------
    def fit(self, demos_by_task: Mapping[str, Sequence[Trajectory]]) -> "LstmForecaster":
        """Train on every demo (task labels unused): windows of ``window`` samples at ``rate_hz`` in, the next
        ``window`` out, every 1 / rate_hz along each demo."""
        torch = _torch()
        # tiny ops: threads only add overhead, and the machine is shared
        torch.set_num_threads(1)
        cfg = self.config
        w = cfg.window
        xs, ys = [], []
        demos = [d for ds in demos_by_task.values() for d in ds]
        if not demos:
            raise PredictionError("no demonstrations to train the LSTM on")
        self.channels = demos[0].channels
        for d in demos:
            t_end = np.arange(d.t_s[0], d.t_s[-1] - cfg.horizon_s + 1e-9, 1.0 / cfg.rate_hz)
            if t_end.shape[0] == 0:
                continue
            xs.append(context_windows(d.t_s, d.values, t_end, w, cfg.rate_hz))
            ys.append(context_windows(d.t_s, d.values, t_end + cfg.horizon_s, w, cfg.rate_hz))
        if not xs:
            raise PredictionError(f"every demo is shorter than the horizon ({cfg.horizon_s} s)")
        x = np.concatenate(xs)  # (N, w, C)
        y = np.concatenate(ys)
        n_ch = x.shape[2]
        self._mean = x.reshape(-1, n_ch).mean(axis=0)
        self._std = np.maximum(x.reshape(-1, n_ch).std(axis=0), 1e-6)
        xg = torch.from_numpy(((x - self._mean) / self._std).transpose(2, 0, 1).astype(np.float32))  # (C, N, w)
        yg = torch.from_numpy(((y - self._mean) / self._std).transpose(2, 0, 1).astype(np.float32))
        n_seeds = len(cfg.seeds)
        xg, yg = xg.repeat(n_seeds, 1, 1), yg.repeat(n_seeds, 1, 1)  # (G, N, w), model g = seed g // C, channel g % C
        p = self._init_params(n_ch)
        opt = torch.optim.Adam(list(p.values()), lr=cfg.lr)
        gens = [torch.Generator().manual_seed(10_000 + int(s)) for s in cfg.seeds]
        n = xg.shape[1]
        g_idx = torch.arange(xg.shape[0])[:, None]
        steps = (n + cfg.batch_size - 1) // cfg.batch_size
        for _ in tqdm(range(cfg.epochs), desc=f"LSTM {cfg.horizon_s:g} s", disable=not self.progress, unit="epoch"):
            perm = torch.cat([torch.stack([torch.randperm(n, generator=gen)] * n_ch) for gen in gens])  # (G, N)
            for s in range(steps):
                idx = perm[:, s * cfg.batch_size : (s + 1) * cfg.batch_size]
                out = self._forward(p, xg[g_idx, idx])
                # sum over models of each model's mean loss: every model gets exactly its own gradient
                loss = ((out - yg[g_idx, idx]) ** 2).mean(dim=(1, 2)).sum()
                opt.zero_grad()
                loss.backward()
                opt.step()
        self._params = {k: v.detach() for k, v in p.items()}
        self._n_ch = n_ch
        return self

    def forecast_windows(self, windows: np.ndarray) -> np.ndarray:
        """Run every replicate on input windows (B, window, C) [channel units] -> (S, B, window, C): the
        predicted next ``window`` samples at ``rate_hz`` per seed."""
        torch = _torch()
        if self._params is None:
            raise PredictionError("the LSTM is not trained: call fit() first")
        b, w, c = windows.shape
        if w != self.config.window or c != self._n_ch:
            raise PredictionError(f"windows must have shape (B, {self.config.window}, {self._n_ch}), got {windows.shape}")
        xs = torch.from_numpy(((windows - self._mean) / self._std).transpose(2, 0, 1).astype(np.float32)).repeat(len(self.config.seeds), 1, 1)
        with torch.no_grad():
            out = self._forward(self._params, xs).numpy().astype(np.float64)  # (G, B, w)
        out = out.reshape(len(self.config.seeds), c, b, w).transpose(0, 2, 3, 1)
        return out * self._std + self._mean

    def predict_seeds(self, t_s: np.ndarray, values: np.ndarray, t_query_s: np.ndarray) -> np.ndarray:
        """Per-seed predictions (S, q, C) at query times up to ``horizon_s`` after the newest sample."""
        t, v = check_observations(t_s, values, self._n_ch)
        q = check_query_times(t_query_s)
        win = context_windows(t, v, np.array([t[-1]]), self.config.window, self.config.rate_hz)
        out = self.forecast_windows(win)[:, 0]  # (S, w, C)
        steps = np.clip(np.round((q - t[-1]) * self.config.rate_hz).astype(int), 1, self.config.window) - 1
        return out[:, steps, :]

    def predict(self, t_s: np.ndarray, values: np.ndarray, t_query_s: np.ndarray) -> np.ndarray:
        """Mean over seeds of :meth:`predict_seeds`, shape (q, C)."""
        return self.predict_seeds(t_s, values, t_query_s).mean(axis=0)
