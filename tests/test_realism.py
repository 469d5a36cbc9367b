"""The realism statistics on hand-made demos with known answers, and the real-data loaders on small archives."""

from __future__ import annotations

import io
import tarfile
import zipfile

import numpy as np
import pytest

from operator_station.realism.real_data import (
    GUNPOINT_ARCHIVE,
    REACHES_ARCHIVE,
    default_real_data_dir,
    gunpoint_demos,
    parse_ts,
    reaches_demos,
)
from operator_station.realism.statistics import (
    Demo,
    RealismConfig,
    dtw_path,
    onset_offset,
    robust_sd,
    task_statistics,
)
from shared.errors import DatasetError
from shared.min_jerk import min_jerk_profile

RATE = 100.0


def _reach(t: np.ndarray, t0: float, d: float, delta: np.ndarray) -> np.ndarray:
    tau = np.clip((t - t0) / d, 0.0, 1.0)
    return min_jerk_profile(tau)[:, None] * delta[None, :]


def _demo(moves, total_s: float, name: str = "", **kw) -> Demo:
    """A 3-D demo at rest except for min-jerk movements ``moves`` = [(t0, d, delta), ...]."""
    t = np.arange(int(total_s * RATE)) / RATE
    x = np.zeros((t.size, 3))
    for t0, d, delta in moves:
        x = x + _reach(t, t0, d, np.asarray(delta, dtype=float))
    return Demo("T", x, RATE, name=name, **kw)


X = np.array([0.3, 0.0, 0.0])


def _tau_at(fraction: float) -> float:
    """Where the min-jerk speed 30 tau^2 (1 - tau)^2 first reaches ``fraction`` of its peak 1.875 (analytic)."""
    q = np.sqrt(fraction * 1.875 / 30.0)  # tau (1 - tau)
    return float((1.0 - np.sqrt(1.0 - 4.0 * q)) / 2.0)


def test_onset_offset_of_a_min_jerk_reach_and_short_runs_ignored():
    d = _demo([(1.0, 1.0, X)], 3.0)
    v = np.linalg.norm(np.gradient(d.positions, 1 / RATE, axis=0), axis=1)
    i0, i1 = onset_offset(v, 0.10)
    assert i0 == pytest.approx(100 + 100 * _tau_at(0.10), abs=1) and i1 == pytest.approx(200 - 100 * _tau_at(0.10), abs=1)
    v2 = v.copy()
    v2[3] = 0.5 * v.max()  # a one-sample spike is not the motion with min_len 5
    assert onset_offset(v2, 0.10, min_len=5) == (i0, i1)


def test_dtw_recovers_a_known_time_warp():
    u = np.linspace(0.0, 1.0, 200)
    tpl = np.stack([np.sin(2 * np.pi * u), np.cos(3 * np.pi * u)], axis=1)
    warp = u**1.3  # the demo reaches template time u at z = u^(1/1.3)
    demo = np.stack([np.sin(2 * np.pi * warp), np.cos(3 * np.pi * warp)], axis=1)
    pi, pj = dtw_path(demo, tpl, 0.25)
    assert (pi[0], pj[0]) == (0, 0) and (pi[-1], pj[-1]) == (199, 199)
    for uu in (0.2, 0.5, 0.8):
        z = np.mean(pi[pj == round(uu * 199)]) / 199
        assert z == pytest.approx(uu ** (1 / 1.3), abs=0.015)
    same_i, same_j = dtw_path(tpl, tpl, 0.1)
    np.testing.assert_array_equal(same_i, same_j)


def test_duration_scatter_and_uniform_time_scaling():
    """Demos that are one motion uniformly time-scaled by exp(c_k): sd of log T is the (robust) sd of c, the
    halves scale together (rank correlation 1, nothing left given the first half) and phases do not jitter."""
    c = np.array([-0.2, -0.1, -0.03, 0.0, 0.05, 0.12, 0.2])
    demos = []
    for k, ck in enumerate(c):
        s = float(np.exp(ck))
        demos.append(_demo([(0.5, 1.0 * s, X), (0.5 + 1.6 * s, 0.8 * s, -0.6 * X)], 0.5 + 3.0 * s + 1.0, name=str(k)))
    st = task_statistics(demos)
    assert st["sd_log_duration"] == pytest.approx(robust_sd(c), abs=0.01)
    assert st["half_duration_corr"] == pytest.approx(1.0, abs=1e-9)
    assert st["sd_log_second_half_given_first"] < 0.02
    assert st["timing_jitter"] < 0.01
    assert st["movement_cv"] == pytest.approx(robust_sd(np.exp(c)) / np.median(np.exp(c)), abs=0.02)
    assert st["hold_cv"] == pytest.approx(st["movement_cv"], abs=0.03)  # the hold scales with them


def test_hold_cv_of_known_holds_and_fixed_movements():
    holds = np.array([0.5, 0.6, 0.7, 0.8, 0.9, 1.0])
    demos = [_demo([(0.5, 0.8, X), (1.3 + h, 0.8, -X)], 4.0, name=str(k)) for k, h in enumerate(holds)]
    st = task_statistics(demos)
    # a hold is measured between the 5 % speed crossings of the two movements
    measured = holds + 2 * 0.8 * _tau_at(0.05)
    assert st["hold_cv"] == pytest.approx(robust_sd(measured) / np.median(measured), abs=0.03)
    assert st["movement_cv"] < 0.02


def test_spread_over_path_of_offset_copies():
    """Copies of one reach shifted sideways by b_k: RMS distance to the mean is |b_k - mean b|, path 0.3 m."""
    b = np.array([-0.02, -0.01, 0.0, 0.01, 0.02])
    demos = []
    for k, bk in enumerate(b):
        d = _demo([(0.5, 1.0, X)], 2.0, name=str(k))
        demos.append(Demo("T", d.positions + np.array([0.0, bk, 0.0]), RATE, name=str(k)))
    st = task_statistics(demos)
    tail = float(min_jerk_profile(np.array([_tau_at(0.10)]))[0])
    path = 0.3 * (1 - 2 * tail)  # the motion between onset and offset covers all but the 10 % tails
    assert st["spread_over_path"] == pytest.approx(np.mean(np.abs(b - b.mean())) / path, rel=0.03)
    assert st["duration_path_corr"] is None  # every demo has the same duration


def test_peak_count_and_rest_to_peak_speed():
    demos = []
    counts = [1, 2, 3, 1, 2, 3]
    drift = 0.003  # m/s, sideways, over the whole demo
    for k, n in enumerate(counts):
        moves = [(0.5 + 1.2 * i, 0.6, X / n) for i in range(n)]
        d = _demo(moves, 5.0, name=str(k))
        t = np.arange(d.positions.shape[0]) / RATE
        demos.append(Demo("T", d.positions + np.outer(t, [0.0, drift, 0.0]), RATE, name=str(k)))
    st = task_statistics(demos)
    assert st["sd_peak_count"] == pytest.approx(np.std(counts, ddof=1))
    peaks = [np.hypot(1.875 * 0.3 / n / 0.6, drift) for n in counts]
    assert st["rest_over_peak_speed"] == pytest.approx(np.median([drift / p for p in peaks]), rel=0.02)


def test_duration_path_correlation_and_second_half_explained():
    """Longer reaches take longer (rank correlation 1); a return whose amplitude is the reach's is fully
    explained by the first half, an independent one is not."""
    amps = np.array([0.20, 0.24, 0.28, 0.32, 0.36, 0.40])
    rng = np.random.default_rng(0)
    tied, free = [], []
    for k, a in enumerate(amps):
        d = 0.6 + 2.0 * a
        tied.append(_demo([(0.5, d, a * X / 0.3), (0.5 + d, d, -a * X / 0.3)], 1.0 + 2 * d + 0.5, name=str(k)))
        th = rng.uniform(0.0, np.pi)  # same amplitude (same onset rule), independent direction
        free.append(_demo([(0.5, 1.0, X), (2.5, 1.0, 0.3 * np.array([0.0, np.cos(th), np.sin(th)]))], 4.0, name=str(k)))
    st = task_statistics(tied)
    assert st["duration_path_corr"] == pytest.approx(1.0)
    assert st["second_half_explained"] > 0.9
    assert task_statistics(free)["second_half_explained"] < 0.3


def test_bad_demos_are_refused_with_the_reason():
    with pytest.raises(DatasetError, match="finite"):
        Demo("T", np.full((20, 3), np.nan), RATE)
    with pytest.raises(DatasetError, match="does not move"):
        task_statistics([Demo("T", np.zeros((50, 3)), RATE)] * 3)
    with pytest.raises(Exception, match="ridge_fraction"):
        RealismConfig(ridge_fraction=0.0)


# ---- loaders, on small archives laid out as the registry's ----

_TS = """#GunPoint excerpt
@problemName GunPoint
@univariate true
@classLabel true 1 2
@data
{a}:1
{b}:2
"""


def _clip(shift: int) -> str:
    t = np.arange(150) / 30.0
    x = min_jerk_profile(np.clip((t - 1.0 - shift / 30) / 0.8, 0, 1)) - min_jerk_profile(np.clip((t - 3.0) / 0.8, 0, 1))
    return ",".join(f"{v:.6f}" for v in x)


def test_gunpoint_loader_reads_the_wheel_layout(tmp_path):
    whl = tmp_path / "gunpoint-excerpt.whl"
    with zipfile.ZipFile(whl, "w") as z:
        z.writestr("aeon/datasets/data/GunPoint/GunPoint_TRAIN.ts", _TS.format(a=_clip(0), b=_clip(3)))
        z.writestr("aeon/datasets/data/GunPoint/GunPoint_TEST.ts", _TS.format(a=_clip(1), b=_clip(2)))
        z.writestr("aeon/datasets/data/GunPoint/GunPoint_TRAIN.arff", "not read")
    demos = gunpoint_demos(whl)
    assert sorted(d.task for d in demos) == ["gun", "gun", "point", "point"]
    assert all(d.positions.shape == (150, 1) and d.rate_hz == 30.0 for d in demos)
    assert parse_ts(_TS.format(a="1,2,3", b="4,5"))[1][0] == "2"
    with pytest.raises(DatasetError, match="pip download"):
        gunpoint_demos(tmp_path / "missing.whl")


def test_reaches_loader_reads_the_source_archive_and_resamples(tmp_path):
    def csv(n: int, dt_jitter: float) -> bytes:
        rng = np.random.default_rng(n)
        t = 100.0 + np.cumsum(0.004 + rng.uniform(-dt_jitter, dt_jitter, n))
        x = np.stack([np.arange(n), 30 + t - t[0], -10 + 0 * t, 6 + 0 * t, 0 * t, 0 * t, 0 * t, t, 0 * t], axis=1)
        return "\n".join(",".join(f"{v:.6f}" for v in row) for row in x).encode()

    arc = tmp_path / "reaches-excerpt.tar.gz"
    with tarfile.open(arc, "w:gz") as tf:
        for name, data in (("submovements-0.1.1/tests/good_data/li_square_left_10_16.csv", csv(300, 0.001)),
                           ("submovements-0.1.1/tests/good_data/li_square_right_1_6.csv", csv(250, 0.0)),
                           ("submovements-0.1.1/tests/good_data/csv/square_left_10_16_df.csv", b"Time,x\n0,1\n"),
                           ("submovements-0.1.1/tests/dir_with_bad_file_name/li_stub_right_11.csv", csv(20, 0.0))):  # fmt: skip
            info = tarfile.TarInfo(name)
            info.size = len(data)
            tf.addfile(info, io.BytesIO(data))
    demos = {d.name: d for d in reaches_demos(arc)}
    assert set(demos) == {"li_square_left_10_16", "li_square_right_1_6"}
    left = demos["li_square_left_10_16"]
    assert left.task == "square_left" and left.rate_hz == pytest.approx(250.0, rel=0.05)
    # x grows by 1 cm per second of recording: uniform resampling keeps that slope
    slope = np.diff(left.positions[:, 0]) * left.rate_hz
    np.testing.assert_allclose(slope, 1.0, atol=1e-3)


def test_an_archive_with_the_registry_name_must_be_the_registry_file(tmp_path):
    fake = tmp_path / GUNPOINT_ARCHIVE
    with zipfile.ZipFile(fake, "w") as z:
        z.writestr("aeon/datasets/data/GunPoint/GunPoint_TRAIN.ts", _TS.format(a=_clip(0), b=_clip(3)))
    with pytest.raises(DatasetError, match="sha256"):
        gunpoint_demos(fake)


@pytest.mark.skipif(not (default_real_data_dir() / REACHES_ARCHIVE).exists()
                    or not (default_real_data_dir() / GUNPOINT_ARCHIVE).exists(),
                    reason="real-data archives not downloaded (bash deploy/setup.sh does)")  # fmt: skip
def test_the_registry_archives_hold_what_the_loaders_expect():
    gp = gunpoint_demos()
    assert len(gp) == 200 and {d.task for d in gp} == {"gun", "point"}
    assert all(d.positions.shape == (150, 1) for d in gp)
    rc = reaches_demos()
    assert len(rc) == 20 and {d.task for d in rc} == {"square_left", "square_right"}
    assert all(200.0 < d.rate_hz < 300.0 and d.positions.shape[1] == 3 for d in rc)


# ---- the report on a generated dataset ----

@pytest.fixture(scope="module")
def small_dataset():
    from operator_station.humans import generate_dataset

    return generate_dataset("multiple-tasks", 0, tasks=("PickBoxMid", "BottleTable"))


def test_report_puts_each_statistic_beside_the_real_value(small_dataset):
    from operator_station.realism.compare import GENERATED_RANGES, realism_report
    from operator_station.realism.statistics import STATISTICS

    holds = [_demo([(0.5, 0.8, X), (1.3 + h, 0.8, -X)], 4.0, name=str(k)) for k, h in enumerate((0.5, 0.6, 0.7, 0.8))]
    r = realism_report({"multiple-tasks": [small_dataset]}, {"hand-made": holds})
    g = r["datasets"]["multiple-tasks"]
    assert g["generator_version"] == ["2.0.0"] and g["seeds"] == [0]
    assert set(g["statistics"]) == set(STATISTICS) and set(g["checks"]) == set(GENERATED_RANGES)
    for s, e in g["statistics"].items():
        assert "hand-made" in e["real"] and e["range"] == list(GENERATED_RANGES[s])
    assert g["all_hold"] == all(g["checks"].values()) and r["all_hold"] == g["all_hold"]
    assert set(g["tasks"]) == {"PickBoxMid", "BottleTable"}
    assert r["real"]["hand-made"]["median"]["movement_cv"] < 0.02


@pytest.mark.skipif(not (default_real_data_dir() / REACHES_ARCHIVE).exists()
                    or not (default_real_data_dir() / GUNPOINT_ARCHIVE).exists(),
                    reason="real-data archives not downloaded (bash deploy/setup.sh does)")  # fmt: skip
def test_cli_realism_writes_json_and_plot(small_dataset, tmp_path):
    import json

    from operator_station.dataset_cli import main as dataset_main
    from shared.dataset import save_dataset

    d = tmp_path / "mt"
    save_dataset(small_dataset, d)
    assert dataset_main(["realism", str(d), "--json", str(tmp_path / "r.json"), "--plot", str(tmp_path / "r.png")]) == 0
    r = json.loads((tmp_path / "r.json").read_text())
    assert set(r["real"]) == {"gunpoint", "reaches"} and "checks" in r["real"]["reaches"]
    assert r["datasets"]["multiple-tasks"]["statistics"]["spread_over_path"]["real"]["reaches"] is not None
    assert (tmp_path / "r.png").read_bytes()[:4] == b"\x89PNG"
    assert dataset_main(["realism", str(tmp_path / "missing")]) == 1
