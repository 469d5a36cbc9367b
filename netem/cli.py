"""``teleop netem``: run the delay/jitter emulator, list or write profiles, switch a running emulator.

    teleop netem [run] --operator-listen tcp/127.0.0.1:7447 --robot-connect tcp/127.0.0.1:7448 --profile paper
    teleop netem profiles [--write DIR | --show NAME | --tc NAME]
    teleop netem switch --connect tcp/127.0.0.1:7447 --profile fig7_rtt_3000ms
"""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from netem.link import NetemLink
from shared.delay_profiles import BUILTIN_PROFILES, LinkProfile, load_profile, profile_names, tc_netem_lines
from shared.errors import ConfigError, PrescientError
from shared.keys import Keys
from shared.realtime import try_realtime
from shared.transport import TransportConfig, check_exposure, open_session

__all__ = ["NetemConfig", "run", "main"]

log = logging.getLogger("netem")

#: CPython GIL switch interval of the emulator process [s] (default 5e-3)
SWITCH_INTERVAL_S = 2e-4

_EP_HELP = "a Zenoh endpoint, e.g. tcp/127.0.0.1:7447 (repeatable)"


@dataclass(frozen=True)
class NetemConfig:
    """How the emulator joins the two networks.

    Attributes:
        operator_side: the session facing the operator (it usually listens; the operator connects to it).
        robot_side: the session facing the robot (listen for the robot to connect, or connect to the robot).
        robot_id: whose teleoperation key space is forwarded.
        profile: the initial profile.
        seed: random seed (None: the profile's).
        annotate: attach the intended delay to forwarded samples (benchmarks).
        stats_period_s: statistics publication period [s].
        stats_json: write the final statistics to this file at exit.
        realtime: run the process under SCHED_FIFO (if permitted) for a tighter release schedule.
        realtime_priority: its SCHED_FIFO priority (1-99).
        keep_congestion_control: re-publish with the sender's congestion control instead of BLOCK.
        spin_s: yield the processor for this long before each release instead of a timed wake-up [s]
            (:class:`netem.link.NetemLink`); 0: timed wake-ups only.
        secure_dir: the emulator's folder of a secure deployment (``teleop certs``): both sessions use TLS with
            mutual authentication under the emulator's own certificate, a listening side becomes a router with
            deny-by-default access control (docs/security.md). None: plain transport.
    """

    operator_side: TransportConfig
    robot_side: TransportConfig
    robot_id: str = "icub"
    profile: LinkProfile = BUILTIN_PROFILES["paper"]
    seed: int | None = None
    annotate: bool = False
    stats_period_s: float = 1.0
    stats_json: str | None = None
    realtime: bool = False
    realtime_priority: int = 10
    keep_congestion_control: bool = False
    secure_dir: str | None = None
    spin_s: float = 0.0

    def __post_init__(self) -> None:
        if not (self.operator_side.listen or self.operator_side.connect):
            raise ConfigError("the operator side needs --operator-listen or --operator-connect")
        if not (self.robot_side.listen or self.robot_side.connect):
            raise ConfigError("the robot side needs --robot-listen or --robot-connect")
        shared_eps = set(self.operator_side.listen) & set(self.robot_side.listen)
        if shared_eps:
            raise ConfigError(f"the two sides cannot listen on the same endpoint(s) {sorted(shared_eps)}")
        for side in (self.operator_side, self.robot_side):
            if side.multicast_scouting or side.gossip_scouting:
                raise ConfigError("scouting must stay off on both sides, or the stations could bypass the emulator")


def run(cfg: NetemConfig, *, duration_s: float | None = None, stop: threading.Event | None = None) -> dict:
    """Run the emulator until ``duration_s`` elapses or ``stop`` is set; returns the final statistics."""
    stop = stop or threading.Event()
    keys = Keys(cfg.robot_id)
    # The release thread must get the GIL as soon as a message is due: CPython's default switch interval
    # (5 ms) lets a Zenoh callback thread holding the GIL delay a release by that much.
    sys.setswitchinterval(SWITCH_INTERVAL_S)
    if cfg.realtime:
        log.info("netem: real-time scheduling %s", "on" if try_realtime(cfg.realtime_priority) else "unavailable")
    if cfg.secure_dir is not None:
        from shared.secure_transport import SecureDeployment, open_secure_session, secure_transport

        dep = SecureDeployment.load(cfg.secure_dir)
        if dep.robot_id != cfg.robot_id:
            raise ConfigError(f"the secure deployment in {cfg.secure_dir} is for robot id {dep.robot_id!r}, not "
                              f"{cfg.robot_id!r}: pass --robot-id {dep.robot_id}")  # fmt: skip
        op_sec = secure_transport(dep, cfg.operator_side, side="emulator_operator_side")
        rb_sec = secure_transport(dep, cfg.robot_side, side="emulator_robot_side")
        open_op = lambda: open_secure_session(dep, op_sec)  # noqa: E731 (opened one after the other below)
        open_rb = lambda: open_secure_session(dep, rb_sec)  # noqa: E731
    else:
        open_op = lambda: open_session(cfg.operator_side)  # noqa: E731
        open_rb = lambda: open_session(cfg.robot_side)  # noqa: E731
    with open_op() as op_s, open_rb() as rb_s:
        with NetemLink(
            op_s, rb_s, keys, cfg.profile, seed=cfg.seed, annotate=cfg.annotate, stats_period_s=cfg.stats_period_s,
            keep_congestion_control=cfg.keep_congestion_control, spin_s=cfg.spin_s,
        ) as link:
            log.info(
                "netem: forwarding %s, profile %r (%s); operator side %s, robot side %s",
                keys.teleop_space,
                cfg.profile.name,
                cfg.profile.description,
                cfg.operator_side.listen or cfg.operator_side.connect,
                cfg.robot_side.listen or cfg.robot_side.connect,
            )
            print("netem: ready", flush=True)
            deadline = None if duration_s is None else time.monotonic() + duration_s
            while not stop.is_set():
                left = None if deadline is None else deadline - time.monotonic()
                if left is not None and left <= 0:
                    break
                stop.wait(1.0 if left is None else min(left, 1.0))
            stats = link.stats()
    if cfg.stats_json:
        Path(cfg.stats_json).write_text(json.dumps(stats, indent=2, default=str))
    return stats


def _side(args: argparse.Namespace, side: str) -> TransportConfig:
    """One side's settings; without --secure, one reachable from other hosts is refused unless --insecure."""
    cfg = TransportConfig(
        mode=getattr(args, f"{side}_mode"),
        listen=tuple(getattr(args, f"{side}_listen")),
        connect=tuple(getattr(args, f"{side}_connect")),
        config_file=getattr(args, f"{side}_zenoh_config"),
        insecure=args.insecure,
    )
    if args.secure is None:
        check_exposure(cfg, warn=False)  # early: the session itself checks (and warns) again when it opens
    return cfg


def _run_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="teleop netem",
        description="Delay/jitter emulator between the operator's and the robot's Zenoh networks. It forwards the "
        "teleoperation key space in both directions after per-message delays drawn from the profile (forward = "
        "operator -> robot = tau_f, backward = robot -> operator = tau_b). Delays in the profiles are in "
        "milliseconds, times on the command line in seconds. Scouting and shared memory stay off.",
    )
    for side in ("operator", "robot"):
        g = p.add_argument_group(f"{side} side")
        g.add_argument(f"--{side}-listen", action="append", default=[], metavar="ENDPOINT", help=_EP_HELP)
        g.add_argument(f"--{side}-connect", action="append", default=[], metavar="ENDPOINT", help=_EP_HELP)
        g.add_argument(f"--{side}-mode", choices=("peer", "client", "router"), default="peer", help="Zenoh mode")
        g.add_argument(f"--{side}-zenoh-config", default=None, metavar="FILE", help="Zenoh JSON5 file for this side")
    p.add_argument("--profile", default="paper", help=f"profile name or JSON file (default paper); names: {', '.join(profile_names())}")
    p.add_argument("--seed", type=int, default=None, help="random seed (default: the profile's)")
    p.add_argument("--robot-id", default="icub", help="robot id whose key space is forwarded (default icub)")
    p.add_argument("--annotate", action="store_true", help="attach the intended delay to forwarded samples (benchmarks)")
    p.add_argument("--stats-period-s", type=float, default=1.0, help="statistics publication period [s] (0: never)")
    p.add_argument("--stats-json", default=None, metavar="PATH", help="write the final statistics here at exit")
    p.add_argument("--duration-s", type=float, default=None, help="stop after this many seconds (default: run until Ctrl-C)")
    p.add_argument("--realtime", action=argparse.BooleanOptionalAction, default=True,
                   help="SCHED_FIFO scheduling when permitted (default on; release lateness p99 about 0.2 ms instead "
                   "of 1 to 4 ms on a busy virtual machine); falls back to the default scheduler otherwise")
    p.add_argument("--spin-ms", type=float, default=0.0, metavar="MS",
                   help="yield the processor for this long before each release instead of waking on a timer [ms] "
                   "(tighter releases without SCHED_FIFO, at the cost of CPU; default 0: timed wake-ups only)")
    p.add_argument("--keep-congestion-control", action="store_true",
                   help="re-publish with the sender's congestion control (DROP for commands and video) instead of "
                   "BLOCK; with DROP, samples are lost whenever the emulator is starved of CPU")
    p.add_argument("--secure", metavar="DIR", default=None,
                   help="secure mode with the emulator folder written by `teleop certs`: TLS with mutual "
                   "authentication on both sides (endpoints tls/HOST:PORT), access control on a listening side "
                   "(default: plain)")
    p.add_argument("--insecure", action="store_true",
                   help="allow either side to listen beyond loopback (e.g. tcp/0.0.0.0:7447) without --secure: no TLS, "
                   "no access control, anyone who reaches the port can command the robot (lab networks only; logged "
                   "as a warning). Without it such a plain session is refused")
    p.add_argument("--log-level", default="INFO", help="logging level (default INFO)")
    return p


def _main_run(argv: list[str]) -> int:
    args = _run_parser().parse_args(argv)
    logging.basicConfig(level=args.log_level.upper(), format="%(asctime)s %(name)s %(levelname)s %(message)s")
    try:
        cfg = NetemConfig(
            operator_side=_side(args, "operator"),
            robot_side=_side(args, "robot"),
            robot_id=args.robot_id,
            profile=load_profile(args.profile),
            seed=args.seed,
            annotate=args.annotate,
            stats_period_s=args.stats_period_s,
            stats_json=args.stats_json,
            realtime=args.realtime,
            keep_congestion_control=args.keep_congestion_control,
            secure_dir=args.secure,
            spin_s=args.spin_ms * 1e-3,
        )
    except PrescientError as e:
        print(f"teleop netem: {e}", file=sys.stderr)
        return 2
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    try:
        stats = run(cfg, duration_s=args.duration_s, stop=stop)
    except PrescientError as e:
        print(f"teleop netem: {e}", file=sys.stderr)
        return 1
    for d in ("forward", "backward"):
        s = stats[d]
        print(
            f"netem {d}: submitted {s['submitted']}, forwarded {s['forwarded']}, lost {s['lost']}, "
            f"duplicated {s['duplicated']}, release error p99 {s['release_error_ms']['p99']:.3f} ms"
        )
    return 0


def _main_profiles(argv: list[str]) -> int:
    p = argparse.ArgumentParser(prog="teleop netem profiles", description="List, show or write delay profiles (delays in ms).")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--write", metavar="DIR", help="write every built-in profile as DIR/<name>.json")
    g.add_argument("--show", metavar="NAME", help="print one profile as JSON")
    g.add_argument("--tc", metavar="NAME", help="print the equivalent `tc netem` lines for two real Linux hosts")
    p.add_argument("--operator-dev", default="eth0", help="operator host interface towards the robot (with --tc)")
    p.add_argument("--robot-dev", default="eth0", help="robot host interface towards the operator (with --tc)")
    args = p.parse_args(argv)
    try:
        if args.write:
            out = Path(args.write)
            out.mkdir(parents=True, exist_ok=True)
            for name, prof in BUILTIN_PROFILES.items():
                (out / f"{name}.json").write_text(prof.to_json())
            print(f"wrote {len(BUILTIN_PROFILES)} profiles to {out}")
        elif args.show:
            print(load_profile(args.show).to_json(), end="")
        elif args.tc:
            print("\n".join(tc_netem_lines(load_profile(args.tc), operator_dev=args.operator_dev, robot_dev=args.robot_dev)))
        else:
            for name in profile_names():
                prof = load_profile(name)
                print(f"{name:<22} {prof.description}")
    except PrescientError as e:
        print(f"teleop netem profiles: {e}", file=sys.stderr)
        return 2
    return 0


def _main_switch(argv: list[str]) -> int:
    p = argparse.ArgumentParser(
        prog="teleop netem switch", description="Switch a running emulator to another profile (it applies from now on)."
    )
    p.add_argument("--connect", action="append", required=True, metavar="ENDPOINT", help="an emulator side's endpoint")
    p.add_argument("--profile", required=True, help="profile name or JSON file")
    p.add_argument("--seed", type=int, default=None, help="reseed the emulator's random generator")
    p.add_argument("--robot-id", default="icub", help="robot id (default icub)")
    p.add_argument("--secure", metavar="DIR", default=None,
                   help="secure mode with the operator folder written by `teleop certs` (the emulator's access "
                   "control lets only the operator switch it); --connect must then be tls/HOST:PORT")
    args = p.parse_args(argv)
    try:
        prof = load_profile(args.profile)
        payload: dict = {"profile": args.profile} if args.profile in profile_names() else prof.to_dict()
        if args.seed is not None:
            payload["seed"] = args.seed
        keys = Keys(args.robot_id)
        if args.secure is not None:
            from shared.secure_transport import SecureDeployment, open_secure_session, secure_transport

            dep = SecureDeployment.load(args.secure)
            session = open_secure_session(dep, secure_transport(dep, TransportConfig(connect=tuple(args.connect)), side="operator"))
        else:
            session = open_session(TransportConfig(connect=tuple(args.connect)))
        with session as s:
            time.sleep(0.5)  # let the declaration reach the emulator
            s.put(keys.netem_control, json.dumps(payload).encode())
            time.sleep(0.2)
    except PrescientError as e:
        print(f"teleop netem switch: {e}", file=sys.stderr)
        return 2
    print(f"asked the emulator to switch to {prof.name!r}")
    return 0


def main(argv: list[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if args and args[0] == "profiles":
        return _main_profiles(args[1:])
    if args and args[0] == "switch":
        return _main_switch(args[1:])
    if args and args[0] == "run":
        args = args[1:]
    return _main_run(args)


if __name__ == "__main__":
    raise SystemExit(main())
