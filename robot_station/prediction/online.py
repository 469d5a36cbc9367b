"""The incremental predictor the robot station runs each 100 Hz tick.

Per motion: :meth:`OnlinePredictor.reset` at the onset, :meth:`add_sample` for every received command (on the
operator's timeline; out-of-order samples are inserted in time order), :meth:`recognize` once enough of the
motion has arrived (done automatically after ``recognize_after_s`` unless ``auto_recognize=False``), then
:meth:`predict` at the future time the controller needs (eq. 4: newest received time + tau_f + tau_b_hat).

After recognition every new sample costs one Kalman update (eq. 9), per channel by default (C rank-one
m x m updates) or over the full correlated covariance. Re-recognition over the whole received prefix every
``rerecognize_every_s`` corrects an early wrong task or speed; when task or speed change, the posterior is
rebuilt from the prior on every received sample (conditioning first and modulating afterwards would corrupt
the model).

Before recognition, :meth:`predict` returns the newest received sample (what delayed teleoperation shows)
with ``usable = False``.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass

import numpy as np

from robot_station.prediction.basis import rbf_basis
from robot_station.prediction.conditioning import (
    CorrelatedKalman,
    PerChannelKalman,
    condition_blocks_batch,
    condition_full_batch,
)
from robot_station.prediction.config import OnlineConfig
from robot_station.prediction.future_timing import rate_factors
from robot_station.prediction.observation_rate import conditioned_mask, observation_bin
from robot_station.prediction.recognition import Recognition, recognize
from robot_station.prediction.speed_mixture import mixture_mean_std, speed_factors
from robot_station.prediction.task_library import TaskLibrary
from robot_station.prediction.time_modulation import phase
from shared.errors import PredictionError

__all__ = ["Prediction", "OnlinePredictor"]


@dataclass(frozen=True)
class Prediction:
    """What the predictor says about one future time.

    Attributes:
        t_query_s: the queried time [s, operator's timeline].
        values: predicted command, shape (C,) [channel units]; the newest sample before recognition.
        std: posterior std of each channel, shape (C,) [channel units]; NaN before recognition.
        is_recognized: a task has been recognised for this motion.
        task: recognised task (``None`` before recognition).
        alpha: estimated speed (``nan`` before).
        duration_s: expected motion duration D_k / alpha [s] (``nan`` before).
        phase: phase of the query under (task, alpha), in [0, 1] (``nan`` before).
        confidence: calibrated probability the task is right (0 before recognition).
        novelty: exp(prefix NLL under the task - calibrated threshold) (>= 1: the motion fits no task; ``nan`` before).
        usable: recognised, confidence >= ``min_confidence`` and not novel (unless ``novelty_fallback`` is
            off): the station may execute it;
            otherwise it should fall back to the delayed command.
    """

    t_query_s: float
    values: np.ndarray
    std: np.ndarray
    is_recognized: bool
    task: str | None
    alpha: float
    duration_s: float
    phase: float
    confidence: float
    novelty: float
    usable: bool


class OnlinePredictor:
    """Per-tick ProMP predictor for one robot station.

    Args:
        library: the trained task library (channels must match the commands added).
        config: per-channel or correlated updates, recognition timing, re-recognition, confidence threshold.
        auto_recognize: recognise after ``config.recognize_after_s`` of motion and re-recognise every
            ``config.rerecognize_every_s`` inside :meth:`add_sample`; with False the station calls
            :meth:`recognize` itself.
    """

    def __init__(self, library: TaskLibrary, config: OnlineConfig = OnlineConfig(), *, auto_recognize: bool = True) -> None:
        self.library = library
        self.config = config
        self.auto_recognize = auto_recognize
        self._r = np.full(library.n_channels, library.config.obs_var)
        self._future_factors = rate_factors(config.future_sd, config.n_future)
        self.reset()

    # ---- motion lifecycle -------------------------------------------------------------------------------
    def reset(self, t_onset_s: float | None = None) -> None:
        """Forget the current motion; the next motion starts at ``t_onset_s`` (default: its first sample) [s]."""
        self._t: list[float] = []
        self._v: list[np.ndarray] = []
        self._onset = t_onset_s
        self._rec: Recognition | None = None
        # one filter per speed of the speed mixture (alpha x factor), all conditioned on every sample
        self._filters: list[PerChannelKalman | CorrelatedKalman] = []
        #: observation periods the filters hold a sample of (module observation_rate: one sample per period)
        self._bins_conditioned: set[int] = set()
        self._alphas: np.ndarray = np.zeros(0)
        self._t_last_recognition = -np.inf

    @property
    def recognition(self) -> Recognition | None:
        """The current recognition, ``None`` before the first."""
        return self._rec

    @property
    def n_samples(self) -> int:
        return len(self._t)

    @property
    def t_onset_s(self) -> float | None:
        return self._onset if self._onset is not None else (self._t[0] if self._t else None)

    def _t0_s(self) -> float:
        """The onset [s] once there is a sample (the callers below run only then)."""
        t0 = self.t_onset_s
        if t0 is None:
            raise PredictionError("no samples yet: the motion has no onset")
        return t0

    # ---- per tick ---------------------------------------------------------------------------------------
    def add_sample(self, t_s: float, values: np.ndarray) -> None:
        """Add one received command.

        Args:
            t_s: its time on the operator's timeline [s]; may be older than samples already added.
            values: shape (C,), in the library's channel order [channel units].

        Raises:
            PredictionError: wrong shape, NaN/inf, or a time already present (a duplicate).
        """
        v = np.asarray(values, dtype=np.float64)
        if v.shape != (self.library.n_channels,):
            raise PredictionError(
                f"sample has shape {v.shape}, expected ({self.library.n_channels},) in the order of TaskLibrary.channels"
            )
        t = float(t_s)
        if not (np.isfinite(t) and np.all(np.isfinite(v))):
            raise PredictionError("sample contains NaN or inf; drop it")
        i = bisect.bisect_left(self._t, t)
        if i < len(self._t) and self._t[i] == t:
            raise PredictionError(f"a sample at t = {t!r} s was already added (duplicate); drop duplicates before adding")
        self._t.insert(i, t)
        self._v.insert(i, v)
        if self._filters and self._rec is not None and self._take_for_conditioning(t - self._t0_s()):
            tp = self.library.task(self._rec.task)
            z = phase(t - self._t0_s(), tp.duration_s, self._alphas)
            psi = rbf_basis(z, tp.n_basis)
            for f, p in zip(self._filters, psi):
                f.update(p, v)
        if self.auto_recognize:
            self._maybe_recognize()

    def _take_for_conditioning(self, t_rel_s: float) -> bool:
        """Whether the sample ``t_rel_s`` [s] after the onset is conditioned on: the first of its observation
        period (module :mod:`.observation_rate`); records the period when taken."""
        b = observation_bin(t_rel_s, self.library.config.observation_rate_hz)
        if b in self._bins_conditioned:
            return False
        self._bins_conditioned.add(b)
        return True

    def _maybe_recognize(self) -> None:
        t_rel = self._t[-1] - self._t0_s()
        if self._rec is None:
            if t_rel >= self.config.recognize_after_s:
                self.recognize()
        elif self.config.rerecognize_every_s > 0 and t_rel - self._t_last_recognition >= self.config.rerecognize_every_s:
            self.recognize()

    def needs_recognition(self) -> bool:
        """Whether the recognition schedule asks for a (re-)recognition now (for stations that run it
        themselves, outside the tick)."""
        if not self._t:
            return False
        t_rel = self._t[-1] - self._t0_s()
        if self._rec is None:
            return t_rel >= self.config.recognize_after_s
        return self.config.rerecognize_every_s > 0 and t_rel - self._t_last_recognition >= self.config.rerecognize_every_s

    def recognize(self) -> Recognition:
        """(Re-)recognise task and speed over every sample received since the onset (eq. 8); rebuild the
        posterior from the prior when the task or speed changed."""
        if not self._t:
            raise PredictionError("no samples yet: add the motion's first samples before recognising")
        t = np.asarray(self._t) - self._t0_s()
        v = np.stack(self._v)
        lib = self.library
        # one sample per observation period, as conditioned on (module observation_rate)
        keep = conditioned_mask(t, lib.config.observation_rate_hz)
        t, v = t[keep], v[keep]
        rec = recognize(lib.tasks, lib.channel_scale, lib.config, lib.calibration, t, v, lib.channels)
        self._t_last_recognition = float(t[-1])
        changed = self._rec is None or rec.task != self._rec.task or rec.alpha != self._rec.alpha
        self._rec = rec
        if changed:
            self._rebuild(t, v)
        return rec

    def set_recognition(self, recognition: Recognition) -> None:
        """Impose a recognition (e.g. made offline at a known fraction of the motion) and rebuild the posterior."""
        self._rec = recognition
        t = np.asarray(self._t) - (self.t_onset_s or 0.0)
        self._rebuild(t, np.stack(self._v) if self._v else np.zeros((0, self.library.n_channels)))

    def _rebuild(self, t_rel: np.ndarray, v: np.ndarray) -> None:
        rec = self._rec
        if rec is None:
            raise PredictionError("rebuild before recognition: recognise the task first")
        tp = self.library.task(rec.task)
        self._alphas = rec.alpha * speed_factors(self.config.speed_spread, self.config.n_speeds)
        self._filters = []
        rate_hz = self.library.config.observation_rate_hz
        keep = conditioned_mask(t_rel, rate_hz)
        t_rel, v = t_rel[keep], v[keep]
        self._bins_conditioned = {observation_bin(float(t), rate_hz) for t in t_rel}
        for alpha in self._alphas:
            if self.config.correlated:
                mu, sigma = tp.mu_w, tp.sigma_w
                if t_rel.shape[0]:
                    psi = rbf_basis(phase(t_rel, tp.duration_s, alpha), tp.n_basis)
                    mu, sigma = condition_full_batch(mu, sigma, psi, v, self._r)
                self._filters.append(CorrelatedKalman(mu, sigma, self._r, tp.n_channels))
            else:
                mu, sigma = tp.mu_blocks, tp.sigma_blocks
                if t_rel.shape[0]:
                    psi = rbf_basis(phase(t_rel, tp.duration_s, alpha), tp.n_basis)
                    mu, sigma = condition_blocks_batch(mu, sigma, psi, v, self._r)
                self._filters.append(PerChannelKalman(mu, sigma, self._r))

    def predict(self, t_query_s: float) -> Prediction:
        """The command predicted for ``t_query_s`` [s, operator's timeline] (see :class:`Prediction`)."""
        if not self._t:
            raise PredictionError("no samples yet: nothing to predict from")
        if self._rec is None or not self._filters:
            n = self.library.n_channels
            return Prediction(float(t_query_s), self._v[-1].copy(), np.full(n, np.nan), False, None, np.nan, np.nan, np.nan, 0.0, np.nan, False)
        rec = self._rec
        tp = self.library.task(rec.task)
        t_rel_q = float(t_query_s) - self._t0_s()
        z = float(phase(t_rel_q, tp.duration_s, rec.alpha))
        t_now = self._t[-1] - self._t0_s()
        if self._future_factors.shape[0] > 1 and t_rel_q > t_now:
            # each speed's posterior read at the future rates from the newest sample's phase on
            # (future_timing.future_phases for every speed at once: one basis evaluation per tick)
            z_now = np.clip(t_now * self._alphas / tp.duration_s, 0.0, 1.0)
            z_q = np.clip(z_now[:, None] + (t_rel_q - t_now) * self._alphas[:, None] * self._future_factors[None, :] / tp.duration_s, 0.0, 1.0)
            psis = rbf_basis(z_q.ravel(), tp.n_basis).reshape(z_q.shape[0], z_q.shape[1], tp.n_basis)
        else:
            psis = rbf_basis(phase(t_rel_q, tp.duration_s, self._alphas), tp.n_basis)[:, None, :]
        means, stds = zip(*(f.mean_std(p) for f, p in zip(self._filters, psis)))
        mean, std = mixture_mean_std(np.concatenate(means), np.concatenate(stds))
        usable = rec.confidence >= self.config.min_confidence and not (self.config.novelty_fallback and rec.is_novel)
        return Prediction(
            float(t_query_s), mean, std, True, rec.task, rec.alpha, rec.duration_s, z, rec.confidence, rec.novelty, usable
        )
