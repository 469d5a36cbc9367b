"""Start and stop a group of station processes (the demo, benchmarks and integration tests use it).

Each child runs ``python -m <module> ...`` with its output sent to a log file; stopping sends SIGINT (the
stations shut down cleanly and flush what they recorded), then SIGTERM, then SIGKILL after grace periods.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Sequence

__all__ = ["ManagedProcess", "ProcessGroup"]


@dataclass
class ManagedProcess:
    """One child process and where its output goes."""

    name: str
    popen: subprocess.Popen
    log_path: Path
    _log_file: object = field(repr=False, default=None)

    @property
    def running(self) -> bool:
        return self.popen.poll() is None

    def tail(self, n_lines: int = 30) -> str:
        """The last lines of the process's log (for error messages)."""
        try:
            return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-n_lines:])
        except OSError:
            return ""

    def wait_for_line(self, text: str, timeout_s: float, *, poll_s: float = 0.05) -> None:
        """Wait until the process has printed ``text`` (in the last 400 lines of its log).

        Raises:
            shared.errors.PrescientError: it exited first, or ``timeout_s`` [s] passed; the message holds the
                end of its log.
        """
        from shared.errors import PrescientError

        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if text in self.tail(400):
                return
            if not self.running:
                raise PrescientError(f"{self.name} exited ({self.popen.returncode}) before printing {text!r}:\n{self.tail()}")
            time.sleep(poll_s)
        raise PrescientError(f"{self.name} did not print {text!r} within {timeout_s:.0f} s:\n{self.tail()}")

    def stop(self, grace_s: float = 15.0) -> int | None:
        """SIGINT, wait ``grace_s``; then SIGTERM, wait 2 s; then SIGKILL. Returns the exit code."""
        if self.popen.poll() is None:
            for sig, wait_s in ((signal.SIGINT, grace_s), (signal.SIGTERM, 2.0), (signal.SIGKILL, 2.0)):
                try:
                    self.popen.send_signal(sig)
                except ProcessLookupError:
                    break
                try:
                    self.popen.wait(timeout=wait_s)
                    break
                except subprocess.TimeoutExpired:
                    continue
        if self._log_file is not None:
            self._log_file.close()  # type: ignore[attr-defined]
            self._log_file = None
        return self.popen.poll()


class ProcessGroup:
    """Children started in order and stopped in reverse order (use with ``with``)."""

    def __init__(self, log_dir: Path | str, *, env: Mapping[str, str] | None = None) -> None:
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.env = dict(os.environ if env is None else env)
        self.env.setdefault("PYTHONUNBUFFERED", "1")
        self.processes: list[ManagedProcess] = []

    def start(self, name: str, module: str, args: Sequence[str], *, env: Mapping[str, str] | None = None) -> ManagedProcess:
        """Start ``python -m module args...``; its stdout and stderr go to ``<log_dir>/<name>.log``."""
        log_path = self.log_dir / f"{name}.log"
        log_file = open(log_path, "wb")
        child_env = dict(self.env)
        if env:
            child_env.update(env)
        popen = subprocess.Popen(
            [sys.executable, "-m", module, *args],
            stdout=log_file,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            env=child_env,
        )
        proc = ManagedProcess(name=name, popen=popen, log_path=log_path, _log_file=log_file)
        self.processes.append(proc)
        return proc

    def check_alive(self) -> list[str]:
        """Names of the children that have exited."""
        return [p.name for p in self.processes if not p.running]

    def wait_for(self, proc: ManagedProcess, timeout_s: float) -> int | None:
        """Wait for one child to exit by itself; returns its exit code or None on timeout."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            code = proc.popen.poll()
            if code is not None:
                return code
            time.sleep(0.05)
        return None

    def stop_all(self, grace_s: float = 15.0) -> dict[str, int | None]:
        codes = {}
        for p in reversed(self.processes):
            codes[p.name] = p.stop(grace_s)
        return codes

    def __enter__(self) -> "ProcessGroup":
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop_all()
