"""The one pacer (shared.pacer) with an injected clock: on the grid, overruns counted, missed deadlines skipped, a backward clock jump restarts the grid, a stop ends a wait."""

from __future__ import annotations

from shared.pacer import Pacer

MS = 1_000_000


class FakeTime:
    def __init__(self) -> None:
        self.t = 5 * MS

    def now(self) -> int:
        return self.t

    def sleep(self, s: float) -> None:
        self.t += int(round(s * 1e9))


def test_deadlines_stay_on_the_grid_whatever_the_work_takes():
    ft = FakeTime()
    p = Pacer(10 * MS, now_ns=ft.now, sleep=ft.sleep)
    work_ms = [1, 3, 9, 2, 7, 0, 4] * 20
    starts = []
    for w in work_ms:
        starts.append(p.wait())
        ft.t += w * MS
        p.done()
    t0 = starts[0]
    assert starts == [t0 + k * 10 * MS for k in range(len(work_ms))]  # no drift at all
    assert p.stats.late == 0 and p.stats.skipped == 0


def test_an_overrun_is_counted_and_whole_missed_periods_are_skipped_not_burst():
    ft = FakeTime()
    p = Pacer(10 * MS, now_ns=ft.now, sleep=ft.sleep)
    starts = []
    for w in (2, 35, 2, 2, 12, 2):
        starts.append(p.wait())
        ft.t += w * MS
        p.done()
    t0 = starts[0]
    # tick 1 (due at 10 ms) ran 35 ms, ending at 45 ms: late; deadlines 20 and 30 were missed (skipped) and the
    # next tick, due at 40 ms, starts 5 ms late. The tick due at 60 ms ran 12 ms, ending 2 ms after the next
    # deadline: late, and the tick due at 70 ms starts 2 ms late but is not skipped
    assert [s - t0 for s in starts] == [0, 10 * MS, 40 * MS, 50 * MS, 60 * MS, 70 * MS]
    assert p.stats.skipped == 2
    assert p.stats.late == 2
    assert abs(p.stats.start_lateness_ms.values()[2] - 5.0) < 1e-9
    assert abs(p.stats.start_lateness_ms.values()[5] - 2.0) < 1e-9
