"""The web console in a real browser: Debian's chromium, headless, driven by Playwright.

A real service, controller (kinematic plant) and viewer run on loopback. The page must load
without a console error, show the robot's marker moving and the plots updating while the
mission runs, and stop the controller with its E-STOP button (exit status 3); held keys must
drive a manual controller at 10 Hz and send a zero on release. Screenshots go to the test's
temporary folder. Nothing is downloaded: the browser is the system's (``.ci/run`` installs it).
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest
from live_view import free_endpoint, start_control, start_viewer, wait_until

CHROMIUM = Path("/usr/bin/chromium")
ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
WAIT_MS = 60_000

if not CHROMIUM.exists():
    if os.environ.get("CI"):
        raise RuntimeError("CI must have Debian's chromium (.ci/run installs it)")
    pytest.skip("no /usr/bin/chromium (apt-get install chromium)", allow_module_level=True)

sync_api = pytest.importorskip("playwright.sync_api")


@pytest.fixture(scope="module")
def browser():
    with sync_api.sync_playwright() as playwright:
        chromium = playwright.chromium.launch(executable_path=str(CHROMIUM), args=ARGS)
        yield chromium
        chromium.close()


@pytest.fixture
def page(browser):
    page = browser.new_page(viewport={"width": 1280, "height": 860})
    page.errors = []
    page.on("console", lambda m: page.errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: page.errors.append(str(e)))
    yield page
    page.close()


def viewer_and_controller(procs, service, *control_args):
    """A viewer listening, and a controller that connects to it and to the service."""
    namespace, service_ep = service
    viz_ep = free_endpoint()
    viewer, urls = start_viewer(procs, namespace, "--listen", viz_ep, "--connect", service_ep)
    control, _ = start_control(procs, namespace, [service_ep, viz_ep], *control_args)
    return viewer, urls, control


def plot_image(page, name: str) -> str:
    return page.evaluate(f"document.getElementById('plot-{name}').toDataURL()")


def test_the_console_follows_a_mission_and_its_estop_stops_it(procs, service, page, tmp_path):
    viewer, urls, control = viewer_and_controller(procs, service, "--rate", "1", "--laps", "2")
    page.goto(urls["console"])
    page.wait_for_function(
        "bbConsole.plans > 0 && bbConsole.state === 'driving' && bbConsole.robotPx",
        timeout=WAIT_MS * 2,
    )
    first = page.evaluate("bbConsole.robotPx")
    plots = {name: plot_image(page, name) for name in ("pitch", "v", "omega")}
    page.screenshot(path=tmp_path / "console-1.png")
    page.wait_for_function(
        f"Math.hypot(bbConsole.robotPx[0] - {first[0]}, bbConsole.robotPx[1] - {first[1]}) > 20",
        timeout=WAIT_MS,
    )
    page.wait_for_timeout(300)  # let the next animation frame draw the plots
    page.screenshot(path=tmp_path / "console-2.png")
    assert (tmp_path / "console-1.png").read_bytes() != (tmp_path / "console-2.png").read_bytes()
    changed = [name for name in plots if plot_image(page, name) != plots[name]]
    assert {"v", "omega"} <= set(changed)
    stats = page.evaluate("bbConsole")
    assert stats["plotPoints"]["v"] > 10 and stats["rateHz"] >= 15, stats
    print(f"telemetry seen by the browser: {stats['rateHz']:.0f} Hz")
    if os.environ.get("BALANCEBOT_SCREENSHOT"):
        shutil.copy(tmp_path / "console-2.png", os.environ["BALANCEBOT_SCREENSHOT"])

    page.click("#estop")
    assert control.wait(60) == 3, procs.output(control)[1]
    page.wait_for_function("bbConsole.state === 'estopped'", timeout=WAIT_MS)
    assert page.inner_text("#estop") == "E-STOP SENT"
    assert page.errors == []
    assert procs.stop(viewer) == 0


def test_held_keys_drive_at_10_hz_and_release_sends_zero(procs, service, page):
    viewer, urls, control = viewer_and_controller(procs, service, "--manual", "--rate", "1")
    page.goto(urls["console"])
    page.wait_for_function("bbConsole.state === 'manual'", timeout=WAIT_MS * 2)
    page.focus("body")
    before = page.evaluate("[bbConsole.cmdSent, performance.now()]")
    page.keyboard.down("w")
    page.wait_for_function("bbConsole.v > 0.2", timeout=WAIT_MS)
    page.wait_for_timeout(1000)
    held = page.evaluate("[bbConsole.cmdSent, performance.now()]")
    page.keyboard.up("w")
    page.wait_for_function("bbConsole.lastCmd.linear === 0 && bbConsole.v < 0.02", timeout=WAIT_MS)
    rate = (held[0] - before[0]) / ((held[1] - before[1]) / 1000.0)
    assert 5.0 <= rate <= 15.0, rate
    sent = page.evaluate("bbConsole.cmdSent")
    page.wait_for_timeout(500)
    assert page.evaluate("bbConsole.cmdSent") == sent  # nothing more after the zero
    assert page.errors == []
    assert procs.stop(control) == 0
    assert procs.stop(viewer) == 0
    wait_until(lambda: control.poll() is not None, 10.0, "the controller")
