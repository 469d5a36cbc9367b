"""The umbrella command ``teleop``: one entry point, subcommands implemented where they belong.

``teleop <command> [<subcommand>] [args...]``. Each entry maps to ``module:function``; the function takes
``argv: list[str] | None`` and returns an exit code. Modules are imported lazily so an operator host without
the robot extras (MuJoCo, PlaCo) can still run ``teleop operator`` and ``teleop netem``.
"""

from __future__ import annotations

import importlib
import sys
from typing import Callable, Mapping, Union

__all__ = ["COMMANDS", "main"]

Entry = Union[str, Mapping[str, str]]

#: command -> "module:function", or subcommand -> "module:function" for grouped commands
COMMANDS: Mapping[str, Entry] = {
    "robot": "robot_station.cli:main",
    "operator": "operator_station.cli:main",
    "netem": "netem.cli:main",
    "demo": "lab.demo:main",
    "dataset": "operator_station.dataset_cli:main",
    "train": "robot_station.prediction.train:main",
    "report": "lab.report:main",
    "certs": "shared.certs:main",
    "bench": {
        "netem": "lab.bench_netem:main",
        "clock": "lab.bench_clock:main",
        "robot": "lab.bench_robot:main",
        "predictor": "lab.bench_predictor:main",
        "faults": "lab.bench_faults:main",
        "attacks": "lab.bench_attacks:main",
        "soak": "lab.bench_soak:main",
        "video": "lab.bench_video:main",
        "input": "lab.bench_input:main",
    },
    "record": "operator_station.record_cli:main",
    "tools": {
        "mvn-send": "lab.mvn_send:main",
    },
    "experiment": {
        "prediction": "lab.experiments.prediction:main",
        "compensation": "lab.experiment_compensation:main",
    },
}

_HELP = {
    "robot": "run the robot station (simulated iCub, controller, predictor, cameras)",
    "operator": "run the operator station (input source, jitter buffer, viewer)",
    "netem": "run the delay/jitter emulator between the two stations",
    "demo": "run emulator + robot + operator on loopback and write a report",
    "dataset": "generate, inspect and plot operator motion datasets",
    "train": "train a ProMP model from a dataset",
    "report": "regenerate a report from session recordings",
    "certs": "create a CA, certificates and keys for a secure deployment",
    "record": "teleoperate without delay and record each demonstration of a task into a dataset",
    "tools": "stand-ins for devices, to try the stations without them (mvn-send: a simulated Xsens MVN suit)",
    # the list is read from the table so that a new benchmark cannot be left out of the help
    "bench": f"benchmarks that print their figures ({', '.join(COMMANDS['bench'])})",
    "experiment": "the paper's experiments (prediction: Fig. 4/5, compensation: Table S2, Fig. 6/7)",
}


def _usage() -> str:
    lines = ["usage: teleop <command> [<subcommand>] [args...]", "", "commands:"]
    for name, entry in COMMANDS.items():
        sub = f" {{{','.join(entry)}}}" if isinstance(entry, Mapping) else ""
        lines.append(f"  {name + sub:<40} {_HELP.get(name, '')}")
    lines.append("")
    lines.append("Run `teleop <command> --help` for the options of a command (units are in each help).")
    return "\n".join(lines)


def _load(target: str) -> Callable[[list[str] | None], int]:
    module_name, func_name = target.split(":")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as e:
        if e.name and (e.name == module_name or module_name.startswith(e.name + ".")):
            raise SystemExit(f"teleop: {module_name} is not available in this version of Prescient") from e
        raise SystemExit(
            f"teleop: this command needs the Python package {e.name!r}, which is not installed; "
            f"install the extra that brings it (`pip install -e '.[robot]'` for the simulator and controller, "
            f"`'.[plot]'` for plots), or the package itself; `bash deploy/setup.sh` installs them all"
        ) from e
    return getattr(module, func_name)


def main(argv: list[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ("-h", "--help", "help"):
        print(_usage())
        return 0
    name, rest = args[0], args[1:]
    entry = COMMANDS.get(name)
    if entry is None:
        print(f"teleop: unknown command {name!r}\n\n{_usage()}", file=sys.stderr)
        return 2
    if isinstance(entry, Mapping):
        if not rest or rest[0] in ("-h", "--help"):
            print(f"usage: teleop {name} {{{','.join(entry)}}} [args...]\n\n{_HELP.get(name, '')}")
            return 0 if rest else 2
        sub = entry.get(rest[0])
        if sub is None:
            print(f"teleop {name}: unknown subcommand {rest[0]!r}; valid: {', '.join(entry)}", file=sys.stderr)
            return 2
        return int(_load(sub)(rest[1:]) or 0)
    return int(_load(entry)(rest) or 0)


if __name__ == "__main__":
    raise SystemExit(main())
