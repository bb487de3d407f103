"""The live dashboard in a real headless Chromium (Debian's), driven by Selenium."""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path

import pytest
from cluster import Cluster, small_job

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
DRIVER = shutil.which("chromedriver")
ARTIFACTS = Path(__file__).resolve().parent.parent / "test-artifacts"

if not (CHROMIUM and DRIVER):
    if os.environ.get("CI") == "true":
        raise RuntimeError(
            "CI=true but chromium/chromedriver are missing (make test installs them with apt-get)"
        )
    pytest.skip(
        "no chromium and chromedriver here (Debian: apt-get install chromium "
        "chromium-driver); the dashboard test needs a real browser",
        allow_module_level=True,
    )


@pytest.fixture
def browser():
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for arg in (
        "--headless=new",
        "--no-sandbox",
        "--disable-gpu",
        "--window-size=1400,1000",
        "--disable-dev-shm-usage",
    ):
        opts.add_argument(arg)
    driver = webdriver.Chrome(service=Service(DRIVER), options=opts)
    yield driver
    driver.quit()


def wait_for(fn, timeout=60, what="condition"):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = fn()
        if value:
            return value
        time.sleep(0.2)
    raise AssertionError(f"timed out waiting for {what}")


def points(driver) -> int:
    return driver.execute_script(
        "return Array.from(document.querySelectorAll('#chart-score polyline'))"
        ".reduce((n, p) => n + p.getAttribute('points').split(' ').filter(Boolean).length, 0)"
    )


def test_dashboard_follows_a_running_job(tmp_path, browser):
    """While a job runs the page lists it, its convergence chart gains points, the
    migration flow fills, and the best robot's path animation draws; a screenshot is kept."""
    c = Cluster(tmp_path)
    try:
        c.start_coordinator()
        c.start_workers(2)
        c.wait_workers(2)
        job = c.submit(
            small_job(islands=2, generations=300, population=80, rooms=["rect-01", "free-walls-07"])
        )
        c.wait_job(job, states=("running",))
        browser.get(c.url + "/")
        wait_for(
            lambda: browser.find_elements("css selector", f"tr[data-job='{job}']"),
            what="the job in the list",
        )
        first = wait_for(lambda: points(browser), what="chart points")
        wait_for(lambda: points(browser) > first + 4, what="the chart to gain points")
        wait_for(
            lambda: browser.execute_script(
                "return document.querySelectorAll('#flow path.flow').length"
            ),
            what="migrations",
        )
        drawn = wait_for(
            lambda: int(
                browser.execute_script(
                    "return document.getElementById('path').dataset.drawnSteps || 0"
                )
            ),
            what="the path animation",
        )
        assert drawn > 0
        assert "island" in browser.find_element("id", "best-figures").text
        ARTIFACTS.mkdir(exist_ok=True)
        browser.save_screenshot(str(ARTIFACTS / "dashboard.png"))
        assert (ARTIFACTS / "dashboard.png").stat().st_size > 10_000
        c.post(f"/api/v1/jobs/{job}/cancel")
    finally:
        c.close()


def test_dashboard_with_closed_reads_asks_for_the_token(tmp_path, browser):
    """With --closed-reads the page says that reads need the token; once it is typed in,
    the job list appears and the job's stream opens (EventSource with access_token)."""
    c = Cluster(tmp_path, extra=["--closed-reads"])
    try:
        c.start_coordinator()
        job = c.submit(small_job())
        browser.get(c.url + "/")
        wait_for(
            lambda: "need the token" in browser.find_element("id", "health").text,
            what="the message that reads need the token",
        )
        assert not browser.find_elements("css selector", f"tr[data-job='{job}']")
        box = browser.find_element("id", "token")
        box.send_keys(c.token)
        browser.execute_script("arguments[0].dispatchEvent(new Event('change'))", box)
        wait_for(
            lambda: browser.find_elements("css selector", f"tr[data-job='{job}']"),
            what="the job in the list",
        )
        wait_for(
            lambda: browser.execute_script(
                "return document.getElementById('job-status').textContent.includes('queued')"
            ),
            what="the job panel",
        )
        assert browser.execute_script("return state.source && state.source.readyState") == 1
    finally:
        c.close()
