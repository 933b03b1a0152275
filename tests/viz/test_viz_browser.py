"""The web console in a real browser: Debian's chromium, headless, driven by Playwright.

A real service, controller (kinematic plant) and viewer run on loopback. The page must load
without a console error, show the robot's marker moving and the plots updating while the
mission runs, and stop the controller with its E-STOP button (exit status 3). Driving is
opt-in: without ``--allow-drive`` the page shows no drive controls and keys send nothing; with
it, held keys drive a manual controller at 10 Hz and send a zero on release, a set-point no
controller receives is shown as not delivered, and after a take-over the robot holds until the
page's RESUME PLAN button is clicked. Screenshots go to the test's
temporary folder. Nothing is downloaded: the browser is the system's (``.ci/run`` installs it).
"""

from __future__ import annotations

import os
import re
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


def viewer_and_controller(procs, service, *control_args, drive: bool = False):
    """A viewer listening (``--allow-drive`` if ``drive``), and a controller that connects to
    it and to the service."""
    viewer, urls, start = viewer_alone(procs, service, drive=drive)
    return viewer, urls, start(*control_args)


def viewer_alone(procs, service, *, drive: bool, arena: bool = False):
    """A viewer listening; and a function that starts a controller connected to it."""
    namespace, service_ep = service
    viz_ep = free_endpoint()
    extra = (["--allow-drive"] if drive else []) + (["--allow-arena"] if arena else [])
    viewer, urls = start_viewer(
        procs, namespace, "--listen", viz_ep, "--connect", service_ep, *extra
    )

    def start(*control_args):
        return start_control(procs, namespace, [service_ep, viz_ep], *control_args)[0]

    return viewer, urls, start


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
    # Driving is opt-in (issue 23): this viewer was started without --allow-drive.
    assert page.is_visible("#drive-off") and not page.is_visible("#drive")
    page.focus("body")
    page.keyboard.press("w")
    assert page.evaluate("bbConsole.cmdSent") == 0 and page.evaluate("bbConsole.drive") is False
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
    viewer, urls, control = viewer_and_controller(
        procs, service, "--manual", "--rate", "1", drive=True
    )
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


def test_undelivered_set_points_are_shown_and_a_take_over_holds_until_resumed(procs, service, page):
    viewer, urls, start = viewer_alone(procs, service, drive=True)
    page.goto(urls["console"])
    page.wait_for_function("bbConsole.drive === true", timeout=WAIT_MS)
    assert page.is_visible("#drive") and not page.is_visible("#drive-off")
    page.focus("body")
    page.keyboard.down("w")  # no controller yet: nobody receives it
    page.wait_for_function("bbConsole.cmdUndelivered > 0", timeout=WAIT_MS)
    page.keyboard.up("w")
    assert "not delivered" in page.inner_text("#drive-state")
    assert page.evaluate("bbConsole.cmdDelivered") == 0

    control = start("--rate", "1", "--laps", "2")
    page.wait_for_function("bbConsole.state === 'driving'", timeout=WAIT_MS * 2)
    page.keyboard.down("a")  # take over: turn on the spot
    page.wait_for_function("bbConsole.state === 'manual'", timeout=WAIT_MS)
    page.wait_for_timeout(500)
    page.keyboard.up("a")
    assert page.evaluate("bbConsole.cmdDelivered") > 0
    page.wait_for_function("bbConsole.state === 'released'", timeout=WAIT_MS)
    # It held for 1.5 s and drove the plan on by itself before issue 23; now it waits.
    seen = page.evaluate("bbConsole.telemetry")
    page.wait_for_function(f"bbConsole.telemetry > {seen} + 75", timeout=WAIT_MS)  # >= 3 s
    assert page.evaluate("bbConsole.state") == "released"
    assert abs(page.evaluate("bbConsole.v")) < 0.05
    page.click("#resume")
    page.wait_for_function("bbConsole.resumeSent === true", timeout=WAIT_MS)
    page.wait_for_function("bbConsole.state === 'driving'", timeout=WAIT_MS)
    # The browser logs each undelivered set-point's 503 reply; nothing else may be logged.
    assert [e for e in page.errors if "status of 503" not in e] == []
    assert procs.stop(control) == 0
    assert procs.stop(viewer) == 0


def test_with_a_token_the_page_keeps_it_in_a_cookie_not_in_its_urls(procs, service, page):
    """Opened as ``/?token=T``, the page drops the token from its address and its feed's URL:
    the HttpOnly cookie the server set carries it (the token still crosses a plain network)."""
    namespace, service_ep = service
    token = "browser-token-0123456789"
    viewer, urls = start_viewer(procs, namespace, "--connect", service_ep, "--token", token)
    assert urls["console"].endswith(f"/?token={token}")
    asked = []
    page.on("request", lambda r: asked.append(r.url))
    page.goto(urls["console"])
    page.wait_for_function("bbConsole.drive === false", timeout=WAIT_MS)  # a status event came
    assert page.evaluate("location.search") == ""
    feeds = [url for url in asked if "/api/events" in url]
    assert feeds and not any("token" in url for url in feeds)
    assert page.evaluate("document.cookie") == ""  # HttpOnly: no script reads it
    assert page.errors == []
    assert procs.stop(viewer) == 0


def test_the_operator_puts_an_obstacle_down_removes_it_and_moves_a_gate(
    procs, service, page, tmp_path
):
    """``--allow-arena`` (docs/interface.md, balancebot viz): a click on the map puts a disk
    down; it shows dashed, then filled once the controller's shared world holds it; its remove
    button takes it away again; a gate picked and a click moves it there."""
    viewer, urls, start = viewer_alone(procs, service, drive=False, arena=True)
    control = start("--manual")
    page.goto(urls["console"])
    page.wait_for_function(
        "bbConsole.arenaAllowed === true && bbConsole.plans > 0", timeout=WAIT_MS * 2
    )
    assert page.is_visible("#arena-edit")
    before = page.evaluate("share.scenario.obstacles.length")
    canvas = page.locator("#arena")
    box = canvas.bounding_box()
    scale = box["width"] / page.evaluate("document.getElementById('arena').width")
    # A corner of the arena, off the course.
    corner = page.evaluate("px(share.scenario.arena.xmin + 0.3, share.scenario.arena.ymin + 0.3)")
    canvas.click(position={"x": corner[0] * scale, "y": corner[1] * scale})
    page.wait_for_function(
        "bbConsole.arenaResult !== null && bbConsole.arenaHeld.length === 1", timeout=WAIT_MS
    )
    assert page.evaluate("bbConsole.arenaResult.ok") is True
    page.wait_for_function("bbConsole.arenaLanded === 1", timeout=WAIT_MS)  # as it lands
    assert page.evaluate("share.scenario.obstacles.length") == before + 1
    page.screenshot(path=tmp_path / "console-arena.png")
    page.click("#arena-obstacles button.remove")
    page.wait_for_function(
        f"bbConsole.arenaHeld.length === 0 && share.scenario.obstacles.length === {before}",
        timeout=WAIT_MS,
    )
    # Move g1: a click 0.1 m to the left of its middle, as drawn.
    g1 = page.evaluate("share.scenario.gates[0]")
    page.select_option("#arena-mode", "gate:" + g1["name"])
    x, y = g1["center"][0] - 0.1, g1["center"][1]
    target = page.evaluate(f"px({x}, {y})")
    canvas.click(position={"x": target[0] * scale, "y": target[1] * scale})
    page.wait_for_function(
        f"Math.abs(share.scenario.gates[0].center[0] - {x}) < 0.02", timeout=WAIT_MS
    )
    assert page.evaluate("bbConsole.arenaSent") == 3
    assert page.evaluate("bbConsole.arenaResult.ok") is True
    assert page.errors == []
    assert procs.stop(control) == 0
    assert procs.stop(viewer) == 0


def test_a_replan_shows_its_time_and_the_time_its_event_lost(procs, service, page):
    """An obstacle put down from the console changes the arena under a timed plan: the
    controller replans, and the console's replans panel shows the count, what the replan took
    and what the event lost (telemetry ``replan``, docs/interface.md)."""
    viewer, urls, start = viewer_alone(procs, service, drive=False, arena=True)
    control = start("--laps", "2")
    page.goto(urls["console"])
    page.wait_for_function(
        "bbConsole.state === 'driving' && bbConsole.replan !== null", timeout=WAIT_MS * 2
    )
    assert page.is_visible("#replans") and page.evaluate("bbConsole.replan.count") == 0
    canvas = page.locator("#arena")
    scale = canvas.bounding_box()["width"] / page.evaluate("document.getElementById('arena').width")
    corner = page.evaluate("px(share.scenario.arena.xmin + 0.3, share.scenario.arena.ymin + 0.3)")
    canvas.click(position={"x": corner[0] * scale, "y": corner[1] * scale})
    page.wait_for_function(
        "bbConsole.replan && bbConsole.replan.count >= 1 && bbConsole.replan.last_took_s !== null",
        timeout=WAIT_MS,
    )
    replan = page.evaluate("bbConsole.replan")
    assert 0.0 < replan["last_took_s"] < 2.0
    assert replan["used"] == 0 or replan["last_lost_s"] is not None
    # The arena's first (a swap may leave the robot off its new trajectory: more may follow).
    assert re.match(r"(the arena changed|strayed|\d+\.\d s behind)", replan["last_reason"])
    text = page.inner_text("#replans")
    assert re.search(r"\d+ asked, \d+ driven; time lost -?\d+\.\d\d s", text), text
    assert re.search(r"took \d+\.\d\d s, lost (-?\d+\.\d\d s|–)", text), text
    assert page.errors == []
    assert procs.stop(control) == 0
    assert procs.stop(viewer) == 0
