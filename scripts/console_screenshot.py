"""Rebuild docs/console.png from the code as it is: a real demo run, the web console in Debian's
chromium (headless, driven by Playwright), photographed while the robot drives its laps.

    .venv/bin/python scripts/console_screenshot.py [--out docs/console.png] [--after 12]

It starts ``balancebot demo --rate 1`` (service, controller and viewer on loopback), reads the
console's address from the demo's stderr, opens it, waits until the page shows a plan and the
robot has driven ``--after`` seconds of robot time, and saves the screenshot. Needs
``/usr/bin/chromium`` (``apt-get install chromium``); nothing is downloaded.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
CHROMIUM = "/usr/bin/chromium"
FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
URL = re.compile(r"console\s+(http://\S+)")


def console_url(proc: subprocess.Popen, timeout_s: float) -> str:
    """The console's address, from the line the demo prints once its viewer is up."""
    deadline = time.monotonic() + timeout_s
    seen = []
    assert proc.stderr is not None
    while time.monotonic() < deadline:
        line = proc.stderr.readline()
        if not line:
            if proc.poll() is not None:
                break
            continue
        seen.append(line)
        found = URL.search(line)
        if found:
            return found.group(1)
    raise SystemExit("the demo did not print its console address:\n" + "".join(seen[-20:]))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(REPO / "docs" / "console.png"))
    parser.add_argument("--after", type=float, default=12.0, help="robot seconds before the shot")
    args = parser.parse_args()
    from playwright.sync_api import sync_playwright

    with tempfile.TemporaryDirectory() as tmp:
        demo = subprocess.Popen(
            [sys.executable, "-m", "balancebot.cli.main", "demo", "--rate", "1", "--out", tmp],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
            cwd=REPO,
        )
        try:
            url = console_url(demo, 180.0)
            with sync_playwright() as p:
                browser = p.chromium.launch(executable_path=CHROMIUM, args=FLAGS)
                page = browser.new_page(viewport={"width": 1280, "height": 800})
                page.goto(url)
                # The page's own state: a plan drawn, then robot time past --after.
                page.wait_for_function(
                    "() => document.body.innerText.includes('driving')", timeout=180_000
                )
                time.sleep(args.after)
                page.screenshot(path=args.out)
                browser.close()
        finally:
            demo.terminate()
            try:
                demo.wait(30)
            except subprocess.TimeoutExpired:
                demo.kill()
    print(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
