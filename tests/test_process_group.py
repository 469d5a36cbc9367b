"""ManagedProcess.wait_for_line: returns once the child printed the line, raises with its log otherwise."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from shared.errors import PrescientError
from lab.process_group import ProcessGroup


def test_wait_for_line_sees_the_line_or_reports_the_exit_and_the_timeout(tmp_path: Path) -> None:
    with ProcessGroup(tmp_path) as group:
        ready = group.start("ready", "timeit", ["-n", "1", "-s", "print('ready: yes', flush=True)",
                                                "import time; time.sleep(5)"])  # fmt: skip
        t0 = time.monotonic()
        ready.wait_for_line("ready: yes", 20.0)
        assert time.monotonic() - t0 < 5.0  # it returned on the line, not when the process ended
        with pytest.raises(PrescientError, match="did not print 'never'"):
            ready.wait_for_line("never", 0.3)
        dead = group.start("dead", "json.tool", ["no-such-file.json"])
        with pytest.raises(PrescientError, match=r"dead exited \(2\) before printing"):
            dead.wait_for_line("ready", 20.0)
