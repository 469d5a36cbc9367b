"""The operator console in a real browser: Debian's headless Chromium, driven by Playwright, against the real robot
station (MuJoCo iCub, PlaCo, cameras) and ``teleop operator --input browser`` as processes on loopback Zenoh.

The console loads and its view updates (frames counted by the page); a pointer drag of the right hand's target
forward moves the robot's right hand reference forward (seen by an independent Zenoh subscriber to the robot's
telemetry); the e-stop button puts the robot in its category-1 stop ("stopping", then "disabled") and the page
shows the acknowledgement; the reset button clears it; closing the tab stops the commands and the robot's
watchdog stops it. A screenshot of the console is written (``console.png`` in the test's folder).
"""

from __future__ import annotations

import shutil
import threading
import time
from pathlib import Path
from typing import Any, Callable

import pytest

pytest.importorskip("placo")
pytest.importorskip("mujoco")
sync_api = pytest.importorskip("playwright.sync_api")

from shared.channels import CHANNEL_INDEX  # noqa: E402
from shared.keys import Keys  # noqa: E402
from shared.messages import Telemetry, decode  # noqa: E402
from shared.transport import TransportConfig, open_session  # noqa: E402

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync"]  # fmt: skip


class _Telemetry:
    """The robot's newest telemetry, as a subscriber on the robot's endpoint sees it (independent of the operator)."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.newest: Telemetry | None = None

    def __call__(self, sample: Any) -> None:
        try:
            msg = decode(sample.payload.to_bytes())
        except Exception:
            return
        if isinstance(msg, Telemetry):
            with self.lock:
                self.newest = msg

    def get(self) -> Telemetry:
        with self.lock:
            assert self.newest is not None, "no telemetry from the robot"
            return self.newest


def _until(pred: Callable[[], Any], timeout_s: float, what: str) -> Any:
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        v = pred()
        if v:
            return v
        time.sleep(0.05)
    pytest.fail(f"timed out after {timeout_s} s waiting for {what}")


@pytest.mark.slow
@pytest.mark.skipif(not Path(CHROMIUM).exists(), reason="needs Debian's chromium (deploy/setup.sh installs it)")
def test_a_person_drives_the_robot_and_stops_it_from_the_console(tmp_path: Path, spawn, loopback_endpoint, wait_line) -> None:  # type: ignore[no-untyped-def]
    ep, keys = loopback_endpoint(), Keys("console")
    robot = spawn("robot", "robot_station", ["--listen", ep, "--robot-id", keys.robot_id, "--duration-s", "150",
                                             "--scene", "PickBoxMid", "--head-size", "160x120", "--external-size",
                                             "160x120", "--fps", "15"])  # fmt: skip
    wait_line(robot, "running: scene", 90)
    op = spawn("operator", "operator_station", ["--connect", ep, "--robot-id", keys.robot_id, "--input", "browser",
                                                "--duration-s", "120", "--latency-measure-s", "1",
                                                "--stats-json", str(tmp_path / "op.json")])  # fmt: skip
    wait_line(op, "operator: console at", 60)
    url = next(ln.split(" at ", 1)[1].strip() for ln in op.tail(80).splitlines() if "console at" in ln)
    assert url.startswith("http://127.0.0.1:") and "?token=" in url
    tel = _Telemetry()
    with open_session(TransportConfig(connect=(ep,))) as zs, sync_api.sync_playwright() as pw:
        sub = zs.declare_subscriber(keys.telemetry, tel)
        ctx = pw.chromium.launch_persistent_context(str(tmp_path / "chromium-profile"), executable_path=CHROMIUM,
                                                    headless=True, args=CHROMIUM_FLAGS,
                                                    viewport={"width": 1400, "height": 950})  # fmt: skip
        try:
            page = ctx.new_page()
            errors: list[str] = []
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.goto(url)
            state = lambda expr: page.evaluate(f"consoleState.{expr}")  # noqa: E731
            _until(lambda: state("controls"), 30, "the page to take control")
            _until(lambda: state("frames") >= 5, 60, "the view to show frames")
            n1 = state("frames")
            _until(lambda: state("frames") >= n1 + 10, 30, "the view to update (10 more frames)")
            # the rest pose is being commanded: wait until the robot executes it
            i_x = CHANNEL_INDEX["r_hand_x"]
            rest_x = page.evaluate("consoleState.targets.r[0]")
            _until(lambda: abs(tel.get().reference[i_x] - rest_x) < 0.005, 30, "the robot to take the console's command")
            x_before = float(tel.get().reference[i_x])

            # drag the right hand's target 8 cm forward (up the top view)
            p = page.evaluate("consoleView.screenOf('top', 'r')")
            page.mouse.move(p["x"], p["y"])
            page.mouse.down()
            px_per_m = page.evaluate("document.getElementById('top').getBoundingClientRect().height / 0.7")
            for k in range(1, 11):
                page.mouse.move(p["x"], p["y"] - k * 0.008 * px_per_m)
                time.sleep(0.03)
            page.mouse.up()
            target_x = page.evaluate("consoleState.targets.r[0]")
            assert target_x == pytest.approx(rest_x + 0.08, abs=0.01)
            _until(lambda: tel.get().reference[i_x] > x_before + 0.06, 20, "the robot's right hand reference to move forward")
            moved = tel.get()
            assert abs(moved.reference[CHANNEL_INDEX["r_hand_y"]] - page.evaluate("consoleState.targets.r[1]")) < 0.01
            _until(lambda: tel.get().r_hand[0] > x_before + 0.04, 20, "the robot's right hand to follow")

            # keys: W raises the waist 3 cm (within the waist range: -3 cm first with S), arrow up leans the torso
            i_w, i_p = CHANNEL_INDEX["waist_z"], CHANNEL_INDEX["torso_pitch"]
            page.click("#top", position={"x": 5, "y": 5})  # focus the page (no target there: nothing moves)
            for key in ("KeyS", "KeyS", "KeyS"):
                page.keyboard.press(key)
            waist_low = _until(lambda: (lambda r: r if r < 0.606 - 0.025 else None)(float(tel.get().reference[i_w])),
                               10, "S to lower the waist reference")  # fmt: skip
            page.keyboard.press("ArrowUp")
            page.keyboard.press("ArrowUp")
            _until(lambda: abs(tel.get().reference[i_p] - 0.1) < 1e-6, 10, "arrow up to lean the torso forward")
            page.keyboard.press("KeyW")
            _until(lambda: tel.get().reference[i_w] > waist_low + 0.009, 10, "W to raise the waist reference")

            # a gamepad (scripted through the Gamepad API: there is no device here): the left stick pushed forward
            page.evaluate("""() => { const pad = {connected: true, axes: [0, -1, 0, 0], buttons: []};
                navigator.getGamepads = () => [pad]; setTimeout(() => { pad.axes = [0, 0, 0, 0]; }, 400); }""")
            i_lx = CHANNEL_INDEX["l_hand_x"]
            lx = float(tel.get().reference[i_lx])
            _until(lambda: page.evaluate("consoleState.source") == "gamepad", 5, "the gamepad to be the source")
            _until(lambda: tel.get().reference[i_lx] > lx + 0.05, 10, "the left stick to move the left hand forward")

            # WebXR: no headset here, so the page's XR state is scripted (poses as XRRigidTransform.matrix gives
            # them); the page sends them as "xr" input and the robot's right hand follows the right grip forward
            def xr(z_grip: float) -> None:
                head = [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 1.64, 0, 1]  # column-major, eyes 1.64 m up
                grip = [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0.2, 1.0, z_grip, 1]
                page.evaluate(f"consoleState.xr = {{pose: {{head: {head}, l_grip: null, r_grip: {grip}}}}}")

            xr(-0.30)
            _until(lambda: page.evaluate("consoleState.last.input.held.source") == "xr", 10, "xr input to be used")
            time.sleep(1.0)  # the hand reference settles at the XR pose
            x_near = float(tel.get().reference[i_x])
            xr(-0.45)  # 15 cm forward (-z in XR)
            _until(lambda: tel.get().reference[i_x] > x_near + 0.04, 10, "the right grip to move the hand forward")
            page.evaluate("consoleState.xr = null")

            # e-stop: the button, the robot's category-1 stop, the acknowledgement on the page, then the reset
            page.screenshot(path=str(tmp_path / "console.png"), full_page=True)
            page.click("#estop")
            _until(lambda: tel.get().info.get("estop") in ("stopping", "disabled"), 10, "the robot to stop")
            _until(lambda: tel.get().info.get("estop") == "disabled", 15, "the robot to disable its actuators")
            _until(lambda: page.get_attribute("#estop-state", "data-ack") == "stop", 10, "the page to show the ack")
            assert "acknowledged the STOP" in page.inner_text("#estop-state")
            page.screenshot(path=str(tmp_path / "console-estop.png"), full_page=True)
            page.click("#reset")
            _until(lambda: tel.get().info.get("estop") == "clear", 15, "the reset to clear the stop")
            _until(lambda: page.get_attribute("#estop-state", "data-ack") == "reset", 10, "the page to show the reset")
            _until(lambda: tel.get().info.get("mode") in ("running", "resuming"), 15, "the robot to run again")

            # space bar = e-stop too
            page.keyboard.press("Space")
            _until(lambda: tel.get().info.get("estop") in ("stopping", "disabled"), 10, "the space bar to stop the robot")
            page.click("#reset")
            _until(lambda: tel.get().info.get("estop") == "clear", 15, "the second reset")
            _until(lambda: tel.get().info.get("mode") in ("running", "resuming"), 15, "the robot to run again")
            page.screenshot(path=str(tmp_path / "console.png"), full_page=True)
            assert not errors, errors

            # the tab closes: commands stop and the robot's watchdog stops it
            page.close()
            _until(lambda: tel.get().info.get("mode") == "stopped", 10, "the watchdog to stop the robot")
        finally:
            ctx.close()
            sub.undeclare()
    op.stop()
    robot.stop()
    import json

    st = json.loads((tmp_path / "op.json").read_text())
    # the page sends its pointer input at 50 Hz while the pointer is its source (78 to a few hundred messages in
    # this test, by how long the waits above take)
    assert st["browser_input"]["accepted_pointer"] > 50 and st["browser_input"]["disconnections"] == 1
    assert st["console"].get("refused_token", 0) == 0 and st["console"]["pages"] == 1
    assert [e["engage"] for e in st["estops"]] == [True, False, True, False]
    assert (tmp_path / "console.png").stat().st_size > 20_000
    print(f"console screenshot: {tmp_path / 'console.png'}")
