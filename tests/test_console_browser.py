"""The console in a real browser: headless Chromium (the distribution's ``chromium`` package) driven by
Playwright's Python API loads the page served for a real node, sees the state update, presses the emergency
stop, sees start refused as the node words it, and presses reset. Skipped, saying why, only where no
Chromium is installed (CI installs it: ``.ci/run``).

The screenshot in docs/ is made by the slow test below (``CONSOLE_SCREENSHOT=docs/console_screenshot.png
pytest tests/test_console_browser.py -m slow``): the rig at 48 m/s in its limit cycle, with the sample
recording's calibration.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

from tunnel_sim.aeroelastic.options.build import build_setup
from tunnel_sim.config import NodeConfig, SimConfig

from support.fixtures_publisher import free_tcp_endpoint  # noqa: E402
from support.waiting import wait_until  # noqa: E402
from test_console import Console  # noqa: E402
from test_node_e2e import NodeThread  # noqa: E402
from test_node_interlocks import _interlock_cfg  # noqa: E402

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
REPO = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="no Chromium installed (apt-get install -y chromium)")


@pytest.fixture(scope="module")
def base_setup():
    return build_setup(SimConfig())


@pytest.fixture
def browser():
    sync_api = pytest.importorskip("playwright.sync_api", reason="playwright (the test extra) is not installed")
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=["--no-sandbox", "--disable-gpu"])
        try:
            yield b
        finally:
            b.close()


def _text(page, selector: str) -> str:
    return page.locator(selector).inner_text()


def _wait_number(page, selector: str, predicate, describe: str, timeout_s: float = 20.0) -> float:
    """Poll a number shown on the page (the page's CSP forbids the string evaluation of wait_for_function)."""
    def value():
        try:
            x = float(_text(page, selector))
        except ValueError:  # "-" before the first state
            return None
        return (x,) if predicate(x) else None  # a tuple: 0.0 is an answer

    return wait_until(value, timeout_s, interval_s=0.1, describe=describe, value=lambda: _text(page, selector))[0]


def test_the_page_shows_the_rig_and_drives_it_through_the_interlocks(base_setup, browser):
    from playwright.sync_api import expect

    ep, rig = free_tcp_endpoint(), "browser"
    cfg = _interlock_cfg(brake_mps2=10.0).replace(node=NodeConfig(aero_model="rom"))
    node = NodeThread(base_setup, cfg, ep, rig, fast=False)
    console = Console(ep, rig)
    node.start()
    closed = False
    try:
        page = browser.new_page(viewport={"width": 1200, "height": 820})
        errors: list[str] = []
        page.on("pageerror", lambda exc: errors.append(str(exc)))
        page.on("console", lambda msg: errors.append(msg.text) if msg.type == "error" else None)
        page.goto(console.server.url)
        expect(page.locator("#node")).to_have_text("node tunnel alive", timeout=20_000)
        expect(page.locator("#run_state")).to_have_text("idle", timeout=20_000)
        # the state updates: the simulation time advances on the page
        t0 = float(_text(page, "#t_s"))
        _wait_number(page, "#t_s", lambda t: t > t0 + 0.5, "the simulation time advancing on the page")
        expect(page.locator("#label-strain")).to_have_text("strain gauge: strain (microstrain)")
        expect(page.locator("#osc-accelerometer")).to_have_text("no oscillation")
        # drive: speed, start
        page.fill("#speed", "8")
        page.click("#btn-speed")
        expect(page.locator("#reply")).to_contain_text("accepted set_speed: idle", timeout=10_000)
        page.click("#btn-start")
        expect(page.locator("#run_state")).to_have_text("running", timeout=10_000)
        _wait_number(page, "#speed_mps", lambda u: u > 7.0, "the fan above 7 m/s on the page")
        # the emergency stop latches; start is refused, the page shows the node's words
        page.click("#btn-estop")
        expect(page.locator("#reply")).to_contain_text("accepted emergency_stop", timeout=10_000)
        expect(page.locator("#estop-banner")).to_be_visible(timeout=10_000)
        expect(page.locator("#estop-banner")).to_contain_text("EMERGENCY STOP LATCHED: emergency_stop by the operator")
        expect(page.locator("#estop")).to_have_text("LATCHED")
        page.click("#btn-start")
        expect(page.locator("#reply")).to_contain_text(
            "refused: start: interlock emergency_stop: the emergency stop is latched", timeout=10_000)
        expect(page.locator("#reply")).to_have_class("reply refused")
        # once the fan has stopped, reset clears the latch
        _wait_number(page, "#speed_mps", lambda u: u < 2.0, "the fan stopped on the page")
        page.click("#btn-reset")
        expect(page.locator("#reply")).to_contain_text("accepted reset: stopped", timeout=10_000)
        expect(page.locator("#estop")).to_have_text("clear", timeout=10_000)
        expect(page.locator("#estop-banner")).to_be_hidden()
        page.screenshot(path=str(Path(os.environ.get("PYTEST_TMP", "/tmp")) / "console_browser_test.png"))
        # the node disappears while the page is open: the page says so and its buttons are off
        node.close()
        closed = True
        expect(page.locator("#node")).to_have_text("NODE GONE: commands are refused", timeout=20_000)
        expect(page.locator("#btn-start")).to_be_disabled()
        assert not errors, errors
    finally:
        if not closed:
            node.close()
        console.close()


@pytest.mark.slow
def test_console_screenshot(base_setup, browser, tmp_path):
    """The README's screenshot: 48 m/s, 0 deg, the limit cycle, calibrated (about 60 s; run with -m slow and
    CONSOLE_SCREENSHOT=docs/console_screenshot.png to write it there)."""
    from playwright.sync_api import expect

    from tunnel_sim.console.signals import load_calibration_factors

    out = Path(os.environ.get("CONSOLE_SCREENSHOT", tmp_path / "console_screenshot.png"))
    ep, rig = free_tcp_endpoint(), "default"
    cfg = SimConfig().replace(node=NodeConfig(aero_model="rom"))
    node = NodeThread(base_setup, cfg, ep, rig, fast=False)
    console = Console(ep, rig)
    console.feed.calibration = load_calibration_factors(REPO / "recordings/samples/alpha0-onset/calibration.json")
    node.start()
    try:
        page = browser.new_page(viewport={"width": 1200, "height": 860})
        page.goto(console.server.url)
        expect(page.locator("#run_state")).to_have_text("idle", timeout=20_000)
        page.fill("#speed", "48")
        page.click("#btn-speed")
        page.click("#btn-start")
        expect(page.locator("#osc-accelerometer")).to_contain_text("limit cycle", timeout=180_000)
        page.fill("#alpha", "1")
        page.click("#btn-alpha")  # refused: the angle interlock, shown as the node words it
        expect(page.locator("#reply")).to_contain_text("interlock alpha_speed", timeout=10_000)
        page.wait_for_timeout(1500)
        page.screenshot(path=str(out), full_page=True)
        assert out.stat().st_size > 10_000
    finally:
        node.close()
        console.close()
