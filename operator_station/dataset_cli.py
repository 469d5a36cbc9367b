"""``teleop dataset generate|stats|plot``: operator motion datasets on disk.

* ``generate --preset multiple-tasks|obstacles|goals --seed N --out DIR``: the train and test splits with the
  paper's Table I sizes, written in the format of ``docs/datasets.md``.
* ``stats DIR [--json PATH]``: per-task counts, durations, peak hand speeds, spread between demonstrations,
  and the calibration figures against the paper.
* ``plot DIR --out FILE.png``: hand paths and speed profiles of every demonstration.
* ``realism DIR... [--json PATH] [--plot FILE.png]``: the realism statistics of the datasets (pooled per
  preset) beside those of real recorded human motion (:mod:`operator_station.realism`), with the ranges.

``DIR`` may also be a published-layout folder (``datasetMultipleTasks/<Task>/p*.csv``) with ``--published``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from shared.dataset import Dataset, load_dataset, load_published, save_dataset
from shared.errors import PrescientError

__all__ = ["main", "generate", "stats"]

_UNITS = (
    "Units: positions in metres in the robot frame (x forward, y left, z up, origin on the floor between the "
    "feet), angles in radians, time in seconds, 100 Hz samples; speeds in m/s."
)


def generate(preset: str, seed: int, out: Path, *, quiet: bool = False, generator: str | None = None) -> Path:
    """Generate ``preset`` with ``seed`` (operator model version ``generator``, default the newest) into ``out``;
    returns the manifest path."""
    from tqdm import tqdm

    from operator_station.humans.presets import GENERATOR_VERSION, generate_dataset

    with tqdm(total=None, desc=f"{preset} seed {seed}", unit="traj", disable=quiet) as bar:

        def progress(done: int, total: int) -> None:
            bar.total = total
            bar.update(done - bar.n)

        ds = generate_dataset(preset, seed, generator=generator or GENERATOR_VERSION, progress=progress)
    return save_dataset(ds, out)


def _load(path: Path, published: bool) -> Dataset:
    return load_published(path) if published else load_dataset(path)


def stats(path: Path, *, published: bool = False, delay_s: float = 0.75) -> dict:
    """Statistics of the dataset at ``path`` (see :func:`operator_station.dataset_stats.dataset_stats`)."""
    from operator_station.dataset_stats import dataset_stats

    return dataset_stats(_load(path, published), delay_s=delay_s)


def realism(dirs: list[Path], *, published: bool = False, real_data: Path | None = None) -> dict:
    """The realism report of ``dirs`` (grouped by preset) against the real sets (see :mod:`operator_station.realism`)."""
    from operator_station.realism.compare import realism_report
    from operator_station.realism.real_data import REAL_SETS, default_real_data_dir

    groups: dict[str, list[Dataset]] = {}
    for d in dirs:
        ds = _load(d, published)
        groups.setdefault(str(ds.manifest.get("preset") or d.name), []).append(ds)
    root = real_data or default_real_data_dir()
    real = {name: load(root / archive) for name, (load, archive) in REAL_SETS.items()}
    return realism_report(groups, real)


def _fmt(v: float | None) -> str:
    return f"{v:8.3f}" if v is not None else "       -"


def _print_realism(r: dict) -> None:
    from operator_station.realism.statistics import STATISTICS

    groups, reals = list(r["datasets"]), list(r["real"])
    print(f"{'statistic':<32}" + "".join(f"{g[:14]:>16}" for g in groups) + "".join(f"{'real ' + n:>16}" for n in reals))
    for s in STATISTICS:
        row = f"{s:<32}"
        for g in groups:
            e = r["datasets"][g]
            row += f"{_fmt(e['statistics'][s]['value'])} {'ok  ' if e['checks'].get(s) else 'FAIL':>7}"
        for n in reals:
            ok = r["real"][n]["checks"].get(s)
            row += f"{_fmt(r['real'][n]['median'].get(s))} {'' if ok is None else ('ok  ' if ok else 'out '):>7}"
        print(row)
    for g in groups:
        print(f"{g}: all ranges hold: {r['datasets'][g]['all_hold']}")


def _print_stats(s: dict) -> None:
    print(f"dataset: {s['dataset']}  train {s['n_train']}  test {s['n_test']}")
    print(f"{'task':<14} {'train':>5} {'test':>5} {'dur mean [s]':>12} {'sd':>5} {'peak v human [m/s]':>19} "
          f"{'spread tr [cm]':>14} {'test-mean [cm]':>14} {'2nd half [cm]':>13} {'delayed [cm]':>12}")  # fmt: skip
    for task, e in s["tasks"].items():
        v = e.get("peak_hand_speed_human_m_s", {})
        cm = lambda k: 100 * e[k]["mean"] if k in e and e[k].get("n") else float("nan")  # noqa: E731
        print(
            f"{task:<14} {e['n_train']:>5} {e['n_test']:>5} {e['duration_s']['mean']:>12.2f} {e['duration_s']['sd']:>5.2f} "
            f"{v.get('min', float('nan')):>8.2f}-{v.get('max', float('nan')):<10.2f} {cm('spread_train_rms_hand_m'):>14.2f} "
            f"{cm('test_to_train_mean_rms_hand_m'):>14.2f} {cm('test_to_train_mean_second_half_rms_hand_m'):>13.2f} "
            f"{cm('delayed_rms_hand_m'):>12.2f}"
        )
    c = s["calibration"]
    print(f"calibration (test set, delay {c['delay_s']} s):")
    for k in ("delayed_rms_hand_m", "test_to_train_mean_rms_hand_m", "test_to_train_mean_second_half_rms_hand_m"):
        if c[k].get("n"):
            print(f"  {k:<44} mean {100 * c[k]['mean']:.2f} cm (min {100 * c[k]['min']:.2f}, max {100 * c[k]['max']:.2f})")
    if c["peak_hand_speed_human_m_s"].get("n"):
        v = c["peak_hand_speed_human_m_s"]
        print(f"  peak hand speed (human)                      {v['min']:.2f} to {v['max']:.2f} m/s")
    for k, ok in c["checks"].items():
        print(f"  {'OK  ' if ok else 'FAIL'} {k}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="teleop dataset", description="Generate, inspect and plot operator motion datasets. " + _UNITS
    )
    sub = parser.add_subparsers(dest="command", required=True)
    g = sub.add_parser("generate", help="generate a dataset preset (paper Table I sizes)", description=_UNITS)
    g.add_argument("--preset", required=True, choices=("multiple-tasks", "obstacles", "goals"))
    g.add_argument("--seed", type=int, default=0, help="dataset seed (integer >= 0; default 0)")
    g.add_argument("--out", type=Path, required=True, help="output directory (created)")
    g.add_argument("--quiet", action="store_true", help="no progress bar")
    g.add_argument("--generator", choices=("1.0.0", "2.0.0"), default=None,
                   help="operator model version (default 2.0.0, the newest; 1.0.0 reproduces earlier datasets)")
    s = sub.add_parser("stats", help="statistics and calibration figures", description=_UNITS)
    s.add_argument("dir", type=Path, help="dataset directory (manifest.json) or published folder with --published")
    s.add_argument("--json", type=Path, help="also write the statistics as JSON to this file")
    s.add_argument("--delay-s", type=float, default=0.75, help="delay of the 'delayed' figure [s] (default 0.75)")
    s.add_argument("--published", action="store_true", help="DIR is in the published layout (<Task>/p*.csv)")
    p = sub.add_parser("plot", help="hand paths and speed profiles of all demonstrations", description=_UNITS)
    p.add_argument("dir", type=Path)
    p.add_argument("--out", type=Path, required=True, help="image file (.png or .pdf)")
    p.add_argument("--published", action="store_true", help="DIR is in the published layout (<Task>/p*.csv)")
    r = sub.add_parser("realism", help="realism statistics beside real human motion", description=_UNITS)
    r.add_argument("dirs", type=Path, nargs="+", help="dataset directories (pooled per preset)")
    r.add_argument("--json", type=Path, help="write the report as JSON to this file")
    r.add_argument("--plot", type=Path, help="write the side-by-side figure (.png) to this file")
    r.add_argument("--published", action="store_true", help="the DIRs are in the published layout")
    r.add_argument("--real-data", type=Path, default=None,
                   help="folder of the real-data archives (default $PRESCIENT_REAL_DATA or <prefix>/share/prescient/real-data)")
    args = parser.parse_args(argv)
    try:
        if args.command == "generate":
            m = generate(args.preset, args.seed, args.out, quiet=args.quiet, generator=args.generator)
            print(f"wrote {m}")
        elif args.command == "stats":
            result = stats(args.dir, published=args.published, delay_s=args.delay_s)
            _print_stats(result)
            if args.json:
                args.json.parent.mkdir(parents=True, exist_ok=True)
                args.json.write_text(json.dumps(result, indent=1) + "\n", encoding="utf-8")
                print(f"wrote {args.json}")
        elif args.command == "realism":
            result = realism(args.dirs, published=args.published, real_data=args.real_data)
            _print_realism(result)
            for path, write in ((args.json, lambda p: p.write_text(json.dumps(result, indent=1) + "\n", encoding="utf-8")),
                                (args.plot, None)):  # fmt: skip
                if path is None:
                    continue
                path.parent.mkdir(parents=True, exist_ok=True)
                if write is not None:
                    write(path)
                else:
                    from operator_station.realism.plot import plot_realism

                    plot_realism(result, path)
                print(f"wrote {path}")
        else:
            from operator_station.dataset_plot import plot_dataset

            print(f"wrote {plot_dataset(_load(args.dir, args.published), args.out)}")
    except PrescientError as e:
        print(f"teleop dataset: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
