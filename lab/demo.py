"""``teleop demo --out DIR``: the whole system on loopback, compensated and uncompensated, and its report.

With no arguments beyond ``--out`` it

1. generates the Multiple Tasks dataset (seed 0) into ``DIR/dataset`` (kept when a rerun finds the same one);
2. trains a task ProMP library on its train split into ``DIR/models/model-<dataset hash>.npz`` (cached: a rerun
   on the same dataset loads it), unless ``--model`` is given;
3. builds the operator's session from a few test motions (never seen in training) separated by rests;
4. runs it twice through real processes on loopback, each run = emulator (``python -m netem``, the paper's
   profile: forward Normal(750 ms, 100 ms), backward 750 ms) + robot station (``python -m robot_station``,
   ``--policy prescient`` then ``--policy delayed``) + operator station (:mod:`lab.operator_session`, its clock
   offset by ``--theta-true-s``, so clock synchronisation is exercised), the same motions and seed;
5. writes ``DIR/report.json`` and ``DIR/plots/*.png`` from the recordings (:mod:`lab.report`),
   ``DIR/operator_view.mp4`` (compensated run) and ``DIR/operator_view_uncompensated.mp4``, and prints a summary.

Phases and elapsed time go to stderr.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

from shared.errors import ConfigError, PrescientError
from lab.process_group import ProcessGroup
from lab.topology import Loopback, start_station

__all__ = ["DemoConfig", "RunResult", "prepare_dataset", "prepare_model", "pick_motions", "scene_of_motions",
           "write_session_plan", "task_report", "run_once",
           "run_demo", "main"]

#: one test motion per scenario of Table I's Multiple Tasks dataset: bottle reaching, box picking, box placing
DEFAULT_TASKS = ("BottleTable", "PickBoxMid", "PlaceBoxTable")


def _default_profile() -> str:
    from shared.delay_profiles import PROFILE_DIR

    p = PROFILE_DIR / "paper.json"
    return str(p) if p.exists() else "paper"


@dataclass(frozen=True)
class DemoConfig:
    """What the demo runs.

    Attributes:
        seed: dataset seed and emulator seed.
        tasks: one test motion of each, in this order.
        motions_per_task: test motions per task.
        theta_true_s: injected offset of the operator's clock (operator clock - robot clock) [s].
        profile: delay profile name or JSON file of the emulator.
        rest_s: rest between two motions [s] (half of it still: longer than the robot's 2 s end-of-motion rule).
        lead_in_s: rest before the first motion [s]: clock sync converges and L is chosen and announced here.
        policies: the runs, in order: (run name, robot policy).
        live_view: the operator's live view ("auto": a window where there is a display, else a local web page).
        startup_timeout_s: longest wait for a station to come up [s].
        watchdog_ms: the robot's command watchdog timeout [ms]: how far the gap since the last new command's
            arrival may exceed the command period (robot clock; the station's default, which the paper's jitter
            does not trip: robot_station/watchdog.py).
        secure: run every hop on TLS with mutual authentication and access control, and sign every command
            (certificates and keys made once in ``<out>/secure`` with ``teleop certs``' functions;
            docs/security.md).
        foxglove_port: serve each run's robot session live to the Foxglove app on ws://127.0.0.1:PORT
            (``teleop robot --foxglove-live``; the runs are one after another, on the same port); None: off.
        generator: version of the operator model that generates the dataset.
    """

    seed: int = 0
    tasks: tuple[str, ...] = DEFAULT_TASKS
    motions_per_task: int = 1
    theta_true_s: float = 3.2
    profile: str = field(default_factory=_default_profile)
    rest_s: float = 5.0
    lead_in_s: float = 8.0
    policies: tuple[tuple[str, str], ...] = (("compensated", "prescient"), ("uncompensated", "delayed"))
    live_view: str = "auto"
    startup_timeout_s: float = 90.0
    watchdog_ms: float = 200.0
    secure: bool = False
    foxglove_port: int | None = None
    generator: str = "2.0.0"

    def __post_init__(self) -> None:
        if not self.tasks or self.motions_per_task < 1:
            raise ConfigError("the demo needs at least one task and one motion per task")
        if self.rest_s / 2 <= 2.0:
            raise ConfigError(f"rest_s = {self.rest_s!r} s: its still half must outlast the robot's 2 s end-of-motion rule")
        if self.lead_in_s < 4.0:
            raise ConfigError(f"lead_in_s = {self.lead_in_s!r} s is too short for clock sync and the choice of L (>= 4 s)")
        bad = [p for _, p in self.policies if p not in ("prescient", "delayed")]
        if bad:
            raise ConfigError(f"unknown policies {bad}; valid: prescient, delayed")


class _Progress:
    def __init__(self) -> None:
        self.t0 = time.monotonic()

    def __call__(self, msg: str) -> None:
        print(f"[demo {time.monotonic() - self.t0:6.1f} s] {msg}", file=sys.stderr, flush=True)


def prepare_dataset(out: Path, seed: int, log: Callable[[str], None], generator: str | None = None) -> Path:
    """``out/dataset`` with the Multiple Tasks dataset of ``seed`` by operator model ``generator`` (default the
    newest; generated unless already there)."""
    from operator_station.humans.presets import GENERATOR_VERSION, generate_dataset

    version = generator or GENERATOR_VERSION
    from shared.dataset import save_dataset

    d = out / "dataset"
    m = d / "manifest.json"
    if m.exists():
        man = json.loads(m.read_text())
        if man.get("preset") == "multiple-tasks" and man.get("seed") == seed and man.get("generator_version") == version:
            log(f"dataset: reusing {d.name}/ (multiple-tasks, seed {seed})")
            return d
    log(f"dataset: generating multiple-tasks, seed {seed}")
    save_dataset(generate_dataset("multiple-tasks", seed, generator=version), d)
    return d


def dataset_hash(dataset_dir: Path) -> str:
    """sha256 of the manifest and of every train-split file (what the model is trained on), 16 hex digits."""
    h = hashlib.sha256((dataset_dir / "manifest.json").read_bytes())
    for f in sorted((dataset_dir / "train").glob("*.csv")):
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def prepare_model(out: Path, dataset_dir: Path, log: Callable[[str], None]) -> Path:
    """The library trained on the dataset's train split, cached by dataset hash.

    Each training demo is cut where the robot's own onset rule puts the motion's start
    (:func:`lab.experiments.compensation.train_library`), the time origin the robot finds online on
    the received stream, so the phase of the prediction and the operator's motion start together.
    """
    from lab.experiments.compensation import train_library
    from robot_station.prescient_policy import PrescientPolicyConfig
    from shared.dataset import load_dataset

    path = out / "models" / f"model-{dataset_hash(dataset_dir)}.npz"
    if path.exists():
        log(f"model: reusing {path.relative_to(out)} (same dataset)")
        return path
    path.parent.mkdir(parents=True, exist_ok=True)
    log("model: training task ProMPs on the train split")
    lib = train_library(load_dataset(dataset_dir, with_human=False).train, PrescientPolicyConfig())
    tmp = path.with_name(path.stem + ".partial.npz")
    lib.save(str(tmp))
    tmp.replace(path)
    return path


def pick_motions(dataset_dir: Path, tasks: Sequence[str], per_task: int) -> list[str]:
    """The first ``per_task`` test trajectories of each task (test motions: never seen in training)."""
    man = json.loads((dataset_dir / "manifest.json").read_text())
    by_task: dict[str, list[str]] = {}
    for e in man["trajectories"]:
        if e["split"] == "test":
            by_task.setdefault(e["task"], []).append(e["name"])
    missing = [t for t in tasks if t not in by_task]
    if missing:
        raise ConfigError(f"tasks {missing} have no test motion; valid: {sorted(by_task)}")
    return [n for t in tasks for n in sorted(by_task[t])[:per_task]]


@dataclass
class RunResult:
    """One run's outcome: exit codes, statistics files read back, and where the recording is."""

    name: str
    policy: str
    exit_codes: dict[str, int | None]
    recording: Path
    video: Path
    stats: dict[str, Any]
    wall_s: float


def _read_json(p: Path) -> dict[str, Any] | None:
    try:
        return json.loads(p.read_text())
    except (OSError, json.JSONDecodeError):
        return None


def run_once(cfg: DemoConfig, name: str, policy: str, *, out: Path, dataset_dir: Path, model: Path,
             motions: Sequence[str], video: Path, log: Callable[[str], None],
             on_running: Callable[[ProcessGroup], None] | None = None) -> RunResult:  # fmt: skip
    """One run: emulator + robot + operator as three processes on loopback (module docstring).

    ``on_running(group)`` is called once the operator runs (tests inject faults there).
    """
    from tqdm import tqdm

    run_dir = out / "runs" / name
    run_dir.mkdir(parents=True, exist_ok=True)
    topo = Loopback.allocate(secure=cfg.secure)
    rec = run_dir / "operator.mcap"
    t0 = time.monotonic()
    scene = scene_of_motions(dataset_dir, motions, out_dir=run_dir, log=log)  # the session plan below overrides it
    robot_args = [*topo.robot_args(), "--policy", policy, "--watchdog-ms", f"{cfg.watchdog_ms:g}",
                  "--scene", scene, "--stats-json", str(run_dir / "robot.json"),
                  "--record-session", str(run_dir / "robot.mcap"),  # the robot side's recording (robot_station/recorder.py)
                  "--session-plan", str(write_session_plan(dataset_dir, motions, cfg, run_dir))]
    if policy == "prescient":
        robot_args += ["--library", str(model)]
    netem_args = [*topo.netem_args(cfg.profile), "--seed", str(cfg.seed), "--stats-period-s", "0",
                  "--stats-json", str(run_dir / "netem.json")]  # fmt: skip
    meta = {"run": name, "policy": policy, "theta_true_ns": int(round(cfg.theta_true_s * 1e9)), "profile": cfg.profile,
            "seed": cfg.seed}  # fmt: skip
    robot_args += ["--meta", json.dumps(meta)]
    op_args = [*topo.operator_args(), "--dataset", str(dataset_dir), "--motions", ",".join(motions),
               "--rest-s", str(cfg.rest_s), "--lead-in-s", str(cfg.lead_in_s), "--clock-offset-s", str(cfg.theta_true_s),
               "--record-session", str(rec), "--record", str(video), "--live-view", cfg.live_view, "--web-port", "0",
               "--meta", json.dumps(meta), "--stats-json", str(run_dir / "operator.json")]  # fmt: skip
    if cfg.secure:
        sec = _secure_deployment(out, log)
        robot_args += ["--secure", str(sec / "robot")]
        netem_args += ["--secure", str(sec / "emulator")]
        op_args += ["--secure", str(sec / "operator")]
    if cfg.foxglove_port is not None:
        robot_args += ["--foxglove-live", "--foxglove-port", str(cfg.foxglove_port)]
        log(f"{name} run: the robot's session will be live in Foxglove at ws://127.0.0.1:{cfg.foxglove_port}")
    codes: dict[str, int | None] = {}
    with ProcessGroup(run_dir / "logs") as group:
        log(f"{name} run: starting the robot station (--policy {policy}, the scene following the session plan)")
        robot = start_station(group, "robot", "robot_station", robot_args, timeout_s=cfg.startup_timeout_s)
        start_station(group, "netem", "netem", netem_args, timeout_s=cfg.startup_timeout_s)
        log(f"{name} run: emulator up ({Path(cfg.profile).stem} profile); starting the operator station "
            f"(clock offset {cfg.theta_true_s:+.1f} s), motions {', '.join(motions)}")  # fmt: skip
        op = start_station(group, "operator", "lab.operator_session", op_args, timeout_s=cfg.startup_timeout_s)
        url = next((ln.split(" at ", 1)[1] for ln in op.tail(50).splitlines() if "operator: live view at" in ln), None)
        if url:
            log(f"{name} run: the operator's live view is at {url}")
        if on_running is not None:
            on_running(group)
        session_s = _session_length_s(dataset_dir, motions, cfg)
        bar = tqdm(total=round(session_s), unit="s", desc=f"{name} run", file=sys.stderr, mininterval=1.0,
                   bar_format="{desc}: {n:.0f}/{total:.0f} s session time |{bar}| {elapsed}",
                   disable=not sys.stderr.isatty())  # fmt: skip
        t_run = time.monotonic()
        next_note = 10
        try:
            while op.running and time.monotonic() - t_run < session_s + 60:
                if not robot.running:
                    raise PrescientError(f"the robot station exited during the run:\n{robot.tail()}")
                time.sleep(0.5)
                bar.n = min(bar.total, round(time.monotonic() - t_run))
                bar.refresh()
                if bar.disable and bar.n >= next_note:  # no terminal: a line every 10 s instead of the bar
                    log(f"{name} run: {bar.n:.0f} of {session_s:.0f} s of the session played")
                    next_note += 10
        finally:
            bar.close()
        codes["operator"] = group.wait_for(op, 30.0)
        codes.update(group.stop_all(grace_s=10.0))
    log(f"{name} run: done in {time.monotonic() - t0:.0f} s, exit codes {codes}")
    stats = {k: _read_json(run_dir / f"{k}.json") for k in ("robot", "netem", "operator")}
    return RunResult(name, policy, codes, rec, video, stats, time.monotonic() - t0)


def _secure_deployment(out: Path, log: Callable[[str], None]) -> Path:
    """``out/secure``: a CA, the three hops' certificates and the operator's signing key (made once, reused)."""
    import datetime as dt

    from shared.certs import DEPLOYMENT_VERSION, CertsConfig, build_deployment, write_deployment

    sec = out / "secure"
    try:
        version = json.loads((sec / "robot" / "deployment.json").read_text()).get("version")
    except (OSError, ValueError, AttributeError):
        version = None
    if not (sec / "ca" / "ca.pem").is_file() or version != DEPLOYMENT_VERSION:
        log("secure mode: creating a CA, certificates and the operator's signing key in secure/"
            + ("" if version is None else f" (replacing those of deployment version {version})"))  # fmt: skip
        write_deployment(build_deployment(CertsConfig(), now=dt.datetime.now(dt.timezone.utc)), sec,
                         overwrite=(sec / "ca" / "ca.pem").is_file())  # fmt: skip
    return sec


def scene_of_motions(dataset_dir: Path, motions: Sequence[str], *, out_dir: Path | None = None,
                     log: Callable[[str], None] | None = None) -> str:
    """The robot's ``--scene`` for a session playing ``motions``.

    With ``out_dir``: one scene holding the objects of every motion, each where that motion's goal (its manifest
    entry's ``goal_m``, robot frame [m]) puts it (:func:`robot_station.scene.scene_for_tasks`), written to
    ``out_dir/scene.json``; when the motions' objects cannot share one scene (two tasks needing the same kind
    of object, the table in two places, objects in the same place), ``log`` says why and the scene is the first
    motion's (:func:`robot_station.scene.scene_for_task`), in which the other motions are played. Without
    ``out_dir``: the first motion's scene."""
    man = json.loads((dataset_dir / "manifest.json").read_text())
    entries = {e["name"]: e for e in man["trajectories"]}
    entry = entries[motions[0]]
    first = str(entry["task"]) if "goal_m" not in entry else (
        f"{entry['task']}@" + ",".join(f"{float(v):.6f}" for v in entry["goal_m"]))  # fmt: skip
    if out_dir is None:
        return first
    from robot_station.scene import scene_for_tasks

    goals = [(str(entries[m]["task"]), entries[m].get("goal_m")) for m in motions]
    try:
        variant = scene_for_tasks(goals, name="session")
    except ConfigError as e:
        if log is not None:
            log(f"scene: the motions' objects cannot share one scene ({e}); playing them in the first motion's scene")
        return first
    path = Path(out_dir) / "scene.json"
    path.write_text(json.dumps(variant.to_mapping(), indent=2) + "\n")
    return str(path)


def write_session_plan(dataset_dir: Path, motions: Sequence[str], cfg: DemoConfig, out_dir: Path) -> Path:
    """``out_dir/session_plan.json``: the robot's session plan (:mod:`robot_station.session_plan`) for the
    operator's session of ``motions`` (the same segments as :func:`lab.operator_session.load_session` with the
    demo's rests; goals from the manifest's ``goal_m``), so the robot's scene follows the session."""
    from lab.operator_session import load_session
    from robot_station.session_plan import plan_from_segments

    man = json.loads((dataset_dir / "manifest.json").read_text())
    goals = {e["name"]: e.get("goal_m") for e in man["trajectories"]}
    session = load_session(dataset_dir, motions, rest_s=cfg.rest_s, lead_in_s=cfg.lead_in_s)
    path = Path(out_dir) / "session_plan.json"
    plan_from_segments(session.segments, goals).write(path)
    return path


def task_report(out: Path, dataset_dir: Path, motions: Sequence[str], cfg: DemoConfig, runs: Sequence[str]) -> dict[str, Any]:
    """The task figures of each run (:func:`lab.task_runs.task_section`) from its robot recording, against the same
    motions played with no delay in this process, and for each failed motion its frames in ``out/failures/`` and
    its time in the run's operator video (:func:`lab.task_runs.failure_frames`)."""
    import numpy as np

    from lab.operator_session import load_session
    from lab.task_runs import failure_frames, play_without_delay, task_section, track_of_recording
    from robot_station.session_plan import load_session_plan

    plan = load_session_plan(write_session_plan(dataset_dir, motions, cfg, out / "runs"))
    session = load_session(dataset_dir, motions, rest_s=cfg.rest_s, lead_in_s=cfg.lead_in_s)
    recs = {r: out / "runs" / r / "robot.mcap" for r in runs if (out / "runs" / r / "robot.mcap").is_file()}
    section = task_section(plan, {r: track_of_recording(p) for r, p in recs.items()},
                           play_without_delay(np.asarray(session.trajectory.values), plan))  # fmt: skip
    for r, p in recs.items():
        op = out / "runs" / r / "operator.mcap"
        section[r]["failures"] = failure_frames(section[r], p, op if op.is_file() else None, out / "failures", r)
    return section


def _session_length_s(dataset_dir: Path, motions: Sequence[str], cfg: DemoConfig) -> float:
    man = json.loads((dataset_dir / "manifest.json").read_text())
    dur = {e["name"]: float(e["duration_s"]) for e in man["trajectories"]}
    return cfg.lead_in_s + sum(dur[m] for m in motions) + cfg.rest_s * (len(motions) - 1) + 0.5


def fast_mode_cross_check(dataset_dir: Path, model: Path, motions: Sequence[str], cfg: DemoConfig) -> dict[str, Any]:
    """The same motions and library through the one-process simulation of the compensation experiment
    (:func:`lab.experiments.compensation.run_condition`: the policy stepped at 100 Hz on sampled
    forward delays, no processes, no timing noise), scored the same way. When the demo's figures agree with
    these, what is left is the policy's (prediction, recognition, blending), not the processes' or the network's.
    """
    import numpy as np

    from lab.experiments.compensation import CompensationExperimentConfig, run_condition
    from lab.experiments.scoring import summarise
    from lab.experiments.session import build_session
    from robot_station.prediction.task_library import TaskLibrary
    from shared.dataset import load_dataset

    test = {t.name: t for t in load_dataset(dataset_dir, with_human=False).test}
    xcfg = CompensationExperimentConfig(seeds=(cfg.seed,), theta_true_s=cfg.theta_true_s, rest_s=cfg.rest_s)
    session = build_session([test[m] for m in motions], rest_s=cfg.rest_s, bridge_s=cfg.rest_s / 2,
                            lead_in_s=cfg.lead_in_s)  # fmt: skip
    comp, uncomp, _, latency_ns, _ = run_condition(TaskLibrary.load(str(model)), session, 1.5,
                                                   np.random.default_rng(cfg.seed), xcfg)  # fmt: skip
    from lab.experiments.scoring import score_motions

    s = summarise(score_motions(session, comp, uncomp, playout_latency_ns=latency_ns))
    return {"round_trip_s": 1.5, "playout_latency_ms": latency_ns / 1e6,
            "compensation_error_cm": s["compensation_error_cm"],
            "never_reached_transition": s["never_reached_transition"]}  # fmt: skip


def _process_summary(r: RunResult) -> dict[str, Any]:
    robot, netem, op = (r.stats.get(k) or {} for k in ("robot", "netem", "operator"))
    counters = robot.get("counters", {})
    return {
        "policy": r.policy,
        "exit_codes": r.exit_codes,
        "wall_s": r.wall_s,
        "robot": {
            "commands_accepted": counters.get("commands_accepted"),
            "commands_rejected": counters.get("commands_rejected"),
            "watchdog_trips": counters.get("watchdog_trips"),
            "late_tick_fraction": robot.get("late_tick_fraction"),
            "tick_ms_p99": robot.get("tick_ms_p99"),
            "link_rejected": (robot.get("link") or {}).get("commands_rejected"),
            "link_rejected_other": (robot.get("link") or {}).get("other_rejected"),
        },
        "operator": {
            "commands_sent": op.get("commands_sent"),
            "frames_received": op.get("frames_received"),
            "telemetry_received": op.get("telemetry_received"),
            "rejected": op.get("rejected"),
            "tick_lateness_ms": op.get("tick_lateness_ms"),
        },
        "netem": netem,
    }


def run_demo(out: Path, cfg: DemoConfig = DemoConfig(), *, model: Path | None = None,
             cross_check: bool = True) -> dict[str, Any]:
    """The whole demo (module docstring); returns the report."""
    from lab.report import regenerate

    log = _Progress()
    out.mkdir(parents=True, exist_ok=True)
    ds = prepare_dataset(out, cfg.seed, log, cfg.generator)
    lib = model if model is not None else prepare_model(out, ds, log)
    motions = pick_motions(ds, cfg.tasks, cfg.motions_per_task)
    processes: dict[str, Any] = {}
    for name, policy in cfg.policies:
        video = out / ("operator_view.mp4" if name == "compensated" else f"operator_view_{name}.mp4")
        r = run_once(cfg, name, policy, out=out, dataset_dir=ds, model=lib, motions=motions, video=video, log=log)
        processes[name] = _process_summary(r)
        (out / "processes.json").write_text(json.dumps(processes, indent=2, default=str) + "\n")
    log("report: scoring the recordings, writing report.json and plots/")
    report = regenerate(out)
    log("tasks: scoring the objects against the same motions played with no delay; frames of failed motions")
    report["tasks"] = task_report(out, ds, motions, cfg, [name for name, _ in cfg.policies])
    if cross_check:
        log("cross-check: the same motions in the one-process simulation of the compensation experiment")
        report["fast_mode_same_motions"] = fast_mode_cross_check(ds, lib, motions, cfg)
    report["wall_time_s"] = time.monotonic() - log.t0
    report["model"] = str(lib.relative_to(out)) if lib.is_relative_to(out) else str(lib)
    (out / "report.json").write_text(json.dumps(report, indent=2, default=str) + "\n")
    log("done")
    return report


def main(argv: list[str] | None = None) -> int:
    from lab.report import summary_lines

    d = DemoConfig()
    p = argparse.ArgumentParser(
        prog="teleop demo",
        description="Run the emulator, the robot station and the operator station as separate processes on loopback "
        "with the paper's delay profile (1.5 s mean round trip), once compensated (prescient policy) and once "
        "uncompensated (delayed), on test motions the model never saw; write DIR/report.json (errors in cm, "
        "times in ms), DIR/plots/*.png and DIR/operator_view.mp4. Phases and elapsed seconds go to stderr.",
    )
    p.add_argument("--out", required=True, type=Path, help="output directory (created; a rerun reuses its dataset and model)")
    p.add_argument("--model", type=Path, default=None, help="trained library (teleop train); default: trained here and cached")
    p.add_argument("--seed", type=int, default=d.seed, help=f"dataset and emulator seed (default {d.seed})")
    p.add_argument("--tasks", default=",".join(d.tasks), help=f"tasks of the test motions, in order (default {','.join(d.tasks)})")
    p.add_argument("--motions-per-task", type=int, default=d.motions_per_task, help="test motions per task (default 1)")
    p.add_argument("--theta-true-s", type=float, default=d.theta_true_s,
                   help=f"offset of the operator's clock from the robot's [s] (default {d.theta_true_s})")
    p.add_argument("--profile", default=d.profile, help="delay profile name or JSON file (default: the paper's)")
    p.add_argument("--cross-check", action=argparse.BooleanOptionalAction, default=True,
                   help="also score the same motions in the one-process simulation of the compensation experiment "
                   "(a few seconds; L = the profile's 750 ms backward delay): when the figures agree, what remains "
                   "is the policy's, not the processes' (default on)")
    p.add_argument("--live-view", choices=("auto", "web", "window", "none"), default=d.live_view,
                   help="the operator's live view: a window if there is a display, else a web page on 127.0.0.1 (auto)")
    p.add_argument("--secure", action="store_true",
                   help="every hop on TLS with mutual authentication and access control, every command signed "
                   "(certificates made in DIR/secure; default: plain)")
    p.add_argument("--foxglove-live", action="store_true",
                   help="serve each run's robot session live to the Foxglove app (Open connection, Foxglove WebSocket, "
                   "ws://127.0.0.1:PORT; docs/operations.md); the recordings open in Foxglove either way")
    p.add_argument("--foxglove-port", type=int, default=8765, metavar="PORT", help="port of --foxglove-live (default 8765)")
    p.add_argument("--generator", choices=("1.0.0", "2.0.0"), default="2.0.0",
                   help="operator model version of the dataset (default 2.0.0; 1.0.0 reproduces earlier demos)")
    a = p.parse_args(argv)
    try:
        cfg = DemoConfig(seed=a.seed, generator=a.generator, tasks=tuple(t for t in a.tasks.split(",") if t),
                         motions_per_task=a.motions_per_task, theta_true_s=a.theta_true_s, profile=a.profile,
                         live_view=a.live_view, secure=a.secure,
                         foxglove_port=a.foxglove_port if a.foxglove_live else None)  # fmt: skip
        report = run_demo(a.out, cfg, model=a.model, cross_check=a.cross_check)
    except PrescientError as e:
        print(f"teleop demo: {e}", file=sys.stderr)
        return 1
    print("\n".join(summary_lines(report)))
    for run, sec in (report.get("tasks") or {}).items():
        if isinstance(sec, dict) and "summary" in sec:
            t = sec["summary"]
            print(f"tasks {run}: {t['task_success']}/{t['n_motions']} succeeded, object in place at onset "
                  f"{t['object_in_place_at_onset']}/{t['n_motions']}")  # fmt: skip
    print(f"wrote {a.out / 'report.json'}, {a.out / 'operator_view.mp4'} and {a.out / 'plots'}/")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
