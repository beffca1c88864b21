"""The operator station in a real browser: headless Chromium aligns the paper world, then aborts.

Needs Chromium and its driver (on Debian: ``apt-get install -y chromium chromium-driver``, which
the README's test command does). Without them this test fails with that message; it is never
skipped. Writes the screenshot of the finished run that the README links to.
"""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path

import httpx
import pytest
from station_server import serving

SCREENSHOT = Path(__file__).resolve().parents[1] / "results" / "serve.png"
INSTALL = "apt-get install -y chromium chromium-driver"


def _binaries() -> tuple[str, str]:
    driver = os.environ.get("CHROMEDRIVER") or shutil.which("chromedriver")
    browser = os.environ.get("CHROMIUM") or next(
        (p for p in map(shutil.which, ("chromium", "chromium-browser", "google-chrome")) if p),
        None)
    if driver is None or browser is None:
        pytest.fail(f"the browser test needs Chromium and chromedriver on PATH ({INSTALL}; "
                    "the README's test command installs them)", pytrace=False)
    return driver, browser


@pytest.fixture(scope="module")
def browser():
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    driver_path, browser_path = _binaries()
    options = webdriver.ChromeOptions()
    options.binary_location = browser_path  # the distribution's browser: nothing downloaded
    for flag in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--disable-gpu",
                 "--window-size=1500,1900", "--no-first-run", "--disable-extensions"):
        options.add_argument(flag)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    service = Service(executable_path=driver_path, log_output=os.devnull)
    driver = webdriver.Chrome(service=service, options=options)
    try:
        yield driver
    finally:
        driver.quit()


def wait_for(predicate, timeout, what):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


@pytest.mark.slow
def test_align_then_abort_in_the_browser(browser):
    """The page aligns the paper world with the 4-axis QP live, then aborts a second run."""
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import Select

    with serving() as (url, station):
        station.warm_up().join(120)
        browser.get(url + "/")
        by_id = lambda name: browser.find_element(By.ID, name)  # noqa: E731
        wait_for(lambda: int(by_id("camera-1").get_attribute("data-frames")) >= 1, 20,
                 "the preview frames")
        Select(by_id("world")).select_by_value("paper")
        Select(by_id("controller")).select_by_value("qp4")
        by_id("start").click()
        wait_for(lambda: "running" in by_id("status").text, 30, "the run to start")
        status = wait_for(lambda: any(w in (t := by_id("status").text)
                                      for w in ("aligned", "failed", "aborted", "error")) and t,
                          60, "the end of the run")
        assert status.startswith("aligned"), status
        for camera in ("camera-1", "camera-2"):
            looks = by_id(camera).get_attribute("data-looks").split(",")
            assert len(looks) >= 2, looks  # the look before the move and after it
            assert len({look.split(":")[1] for look in looks}) == len(looks), looks
        assert int(by_id("misalignment").get_attribute("data-points")) >= 2
        assert int(by_id("internal-force").get_attribute("data-points")) > 100
        assert int(by_id("tact").get_attribute("data-cycles")) >= 2
        assert "aligned" in by_id("result").text
        SCREENSHOT.parent.mkdir(exist_ok=True)
        browser.save_screenshot(str(SCREENSHOT))

        # bad input: a message on the page, nothing started
        Select(by_id("world")).select_by_value("manual")
        by_id("dx").clear()
        by_id("dx").send_keys("5000")
        by_id("start").click()
        wait_for(lambda: "stroke" in by_id("message").text, 10, "the stroke message")
        assert by_id("status").text.startswith("aligned")

        # a second run, aborted while it moves
        Select(by_id("world")).select_by_value("paper")
        Select(by_id("controller")).select_by_value("pid3")
        by_id("speed").clear()
        by_id("speed").send_keys("0.5")
        by_id("start").click()
        wait_for(lambda: by_id("status").text.startswith("running") and "move" in
                 by_id("status").text, 30, "the move")
        by_id("abort").click()
        status = wait_for(lambda: any(w in (t := by_id("status").text)
                                      for w in ("aligned", "failed", "aborted", "error")) and t,
                          30, "the abort")
        assert status.startswith("aborted"), status
        state = httpx.get(url + "/api/runs/current", timeout=10).json()
        assert state["status"] == "aborted"
        assert state["lanes"][0]["stop"]["stop_time_s"] <= 0.05

        errors = [e for e in browser.get_log("browser") if e["level"] == "SEVERE"]
        assert errors == [], errors
