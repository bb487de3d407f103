"""The live dashboard in a real headless Chromium (Debian's), driven by Selenium."""

from __future__ import annotations

import os
import shutil
import time
import zipfile
from pathlib import Path

import pytest
from cluster import Cluster, small_job

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
DRIVER = shutil.which("chromedriver")
ARTIFACTS = Path(__file__).resolve().parents[2] / "test-artifacts"
LIBRARY = "/static/vendor/dygraphs/dygraph.min.js"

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
def browser(tmp_path):
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    downloads = tmp_path / "downloads"
    downloads.mkdir()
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
    opts.add_experimental_option(
        "prefs",
        {"download.default_directory": str(downloads), "download.prompt_for_download": False},
    )
    driver = webdriver.Chrome(service=Service(DRIVER), options=opts)
    driver.execute_cdp_cmd(
        "Browser.setDownloadBehavior", {"behavior": "allow", "downloadPath": str(downloads)}
    )
    driver.downloads = downloads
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


def points(driver, chart="score") -> int:
    """How many values the chart draws (over all its series)."""
    return driver.execute_script(
        "const g = state.charts[arguments[0]]; if (!g) return 0; let n = 0;"
        "for (let r = 0; r < g.numRows(); r++) for (let c = 1; c < g.numColumns(); c++)"
        "  if (g.getValue(r, c) != null) n++;"
        "return n;",
        chart,
    )


def shown(driver, element_id: str) -> bool:
    return driver.find_element("id", element_id).is_displayed()


def open_job_from_list(driver, c: Cluster, job: str) -> None:
    """Click the job's link in the list: the URL becomes the job's, and its page opens."""
    wait_for(
        lambda: driver.find_elements("css selector", f"tr[data-job='{job}'] a"),
        what="the job in the list",
    )
    driver.find_element("css selector", f"tr[data-job='{job}'] a").click()
    wait_for(lambda: driver.current_url.endswith(f"/#/jobs/{job}"), what="the job's URL")
    wait_for(lambda: shown(driver, "job-view"), what="the job's page")


def assert_same_origin(driver, c: Cluster) -> None:
    """Every resource the page loaded (scripts, styles, API reads, the stream) came from
    the coordinator, the chart library included."""
    urls = driver.execute_script(
        "return performance.getEntriesByType('resource').map(e => e.name).concat("
        "Array.from(document.querySelectorAll('script[src], link[href], img[src]'))"
        ".map(e => e.src || e.href))"
    )
    foreign = [u for u in urls if not (u.startswith(c.url + "/") or u.startswith("blob:"))]
    assert not foreign, foreign
    assert c.url + LIBRARY in urls
    assert driver.execute_script("return typeof Dygraph === 'function' && Dygraph.VERSION") == (
        "2.2.1"
    )


def tick_labels(driver, chart: str, axis: str) -> list[str]:
    return driver.execute_script(
        "return Array.from(document.querySelectorAll("
        "'#chart-' + arguments[0] + ' .dygraph-axis-label-' + arguments[1]))"
        ".map(e => e.textContent.trim()).filter(Boolean)",
        chart,
        axis,
    )


def test_dashboard_follows_a_running_job(tmp_path, browser):
    """While a job runs the page lists it; opening it gives it a URL; its convergence
    charts (drawn by the vendored library, with tick labels on both axes) gain points,
    show the values under the mouse and zoom by dragging (all charts follow); the
    migration flow fills and the best robot's path animation draws; Cancel asks for the
    token and cancels the job, which then shows as final; Back returns to the list. A
    screenshot is kept."""
    from selenium.webdriver.common.action_chains import ActionChains

    c = Cluster(tmp_path)
    try:
        c.start_coordinator()
        c.start_workers(2)
        c.wait_workers(2)
        job = c.submit(
            small_job(
                islands=2, generations=3000, population=80, rooms=["rect-01", "free-walls-07"]
            )
        )
        c.wait_job(job, states=("running",))
        browser.get(c.url + "/")
        wait_for(lambda: shown(browser, "list-view"), what="the job list as the start page")
        open_job_from_list(browser, c, job)
        first = wait_for(lambda: points(browser), what="chart points")
        wait_for(lambda: points(browser) > first + 4, what="the chart to gain points")
        for chart in ("mean", "steps", "size"):
            wait_for(lambda chart=chart: points(browser, chart), what=f"the {chart} chart")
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
        assert "(so far)" in browser.find_element("id", "best-figures").text

        # axes: numeric tick labels on x (generations) and y
        wait_for(lambda: len(tick_labels(browser, "score", "x")) >= 3, what="x tick labels")
        for axis in ("x", "y"):
            labels = tick_labels(browser, "score", axis)
            assert len(labels) >= 2, (axis, labels)
            assert all(any(ch.isdigit() for ch in t) for t in labels), labels
        # the legend sits outside the plot and shows the values under the mouse
        chart = browser.find_element("id", "chart-score")
        legend = browser.find_element("id", "legend-score")
        assert "island 0" in legend.text and "generation" not in legend.text
        ActionChains(browser).move_to_element_with_offset(chart, 60, 0).perform()
        wait_for(lambda: "generation" in legend.text, what="the values under the mouse")
        assert any(ch.isdigit() for ch in legend.text.split("island 0", 1)[-1])
        ARTIFACTS.mkdir(exist_ok=True)
        browser.save_screenshot(str(ARTIFACTS / "dashboard.png"))
        assert (ARTIFACTS / "dashboard.png").stat().st_size > 10_000
        # drag to zoom: the x range narrows, and the other charts follow
        full = browser.execute_script("return state.charts.score.xAxisRange()")
        drag = ActionChains(browser).move_to_element_with_offset(chart, -200, 0)
        drag.click_and_hold().move_by_offset(160, 0).release().perform()
        wait_for(
            lambda: browser.execute_script("return state.charts.score.isZoomed('x')"),
            what="the zoom",
        )
        lo, hi = browser.execute_script("return state.charts.score.xAxisRange()")
        assert hi - lo < 0.6 * (full[1] - full[0]), (full, lo, hi)
        assert browser.execute_script("return state.charts.steps.xAxisRange()") == [lo, hi]
        browser.find_element("id", "reset-zoom").click()
        wait_for(
            lambda: not browser.execute_script("return state.charts.score.isZoomed('x')"),
            what="the zoom to reset",
        )
        assert_same_origin(browser, c)

        # cancel: the page asks for the token and sends it as a bearer token
        assert c.get(f"/api/v1/jobs/{job}").json()["status"] == "running"
        browser.find_element("id", "cancel").click()
        wait_for(lambda: shown(browser, "cancel-dialog"), what="the cancel dialog")
        browser.find_element("id", "cancel-token").send_keys(c.token)
        browser.find_element("id", "cancel-confirm").click()
        assert c.wait_job(job, states=("cancelled",), timeout=30)["status"] == "cancelled"
        wait_for(
            lambda: "cancelled (final)" in browser.find_element("id", "job-status").text,
            what="the final status",
        )
        assert browser.execute_script("return sessionStorage.getItem('islandgp-token')") == (
            c.token
        )
        assert not shown(browser, "cancel")
        wait_for(
            lambda: "(final)" in browser.find_element("id", "best-figures").text,
            what="the best shown as final",
        )
        assert "so far" not in browser.find_element("tag name", "body").text

        # the browser's Back returns to the job list
        browser.back()
        wait_for(lambda: shown(browser, "list-view"), what="the job list after Back")
        assert "/#/jobs/" not in browser.current_url
        assert not shown(browser, "job-view")
        browser.forward()
        wait_for(lambda: shown(browser, "job-view"), what="the job again after Forward")
    finally:
        c.close()


def test_dashboard_compares_and_downloads_finished_jobs(tmp_path, browser):
    """With closed reads and the token typed in: ticking two finished jobs in the list and
    pressing Compare draws one series per job on one chart (its own URL); a finished
    job's page (opened from its URL) shows its figures as final, never "so far"; Download
    saves the job's zip, fetched with the token, which holds history.csv and best.txt."""
    c = Cluster(tmp_path, extra=["--closed-reads"])
    try:
        c.start_coordinator()
        c.start_workers(2)
        c.wait_workers(2)
        jobs = [c.submit(small_job(seed=seed)) for seed in (1, 2)]
        for job in jobs:
            c.wait_job(job)
        browser.get(c.url + "/")
        box = browser.find_element("id", "token")
        box.send_keys(c.token)
        browser.execute_script("arguments[0].dispatchEvent(new Event('change'))", box)
        for job in jobs:
            wait_for(
                lambda job=job: browser.find_elements("css selector", f"tr[data-job='{job}']"),
                what="the jobs in the list",
            )
            browser.find_element("css selector", f"tr[data-job='{job}'] input.pick").click()
        compare = browser.find_element("id", "compare")
        wait_for(compare.is_enabled, what="the compare button")
        compare.click()
        wait_for(lambda: "/#/compare/" in browser.current_url, what="the comparison's URL")
        labels = wait_for(
            lambda: browser.execute_script(
                "return state.compare && state.compare.chart && state.compare.chart.getLabels()"
            ),
            what="the comparison chart",
        )
        assert len(labels) == 1 + len(jobs)
        assert [label.split()[0] for label in labels[1:]] == jobs
        colors = browser.execute_script("return state.compare.chart.getColors()")
        assert len(set(colors)) == len(jobs)
        assert browser.execute_script("return state.compare.chart.numRows()") == 7
        assert all(j in browser.find_element("id", "legend-compare").text for j in jobs)
        browser.save_screenshot(str(ARTIFACTS / "dashboard-compare.png"))
        browser.back()
        wait_for(lambda: shown(browser, "list-view"), what="the job list after Back")

        job = jobs[0]
        browser.get(c.url + f"/#/jobs/{job}")
        wait_for(lambda: shown(browser, "job-view"), what="the job's page from its URL")
        wait_for(
            lambda: "(final)" in browser.find_element("id", "best-figures").text,
            what="the final best",
        )
        wait_for(lambda: points(browser) >= 14, what="the whole history drawn")
        assert "finished (final)" in browser.find_element("id", "job-status").text
        assert "so far" not in browser.find_element("tag name", "body").text
        assert not shown(browser, "cancel")
        browser.save_screenshot(str(ARTIFACTS / "dashboard-finished.png"))

        browser.find_element("id", "download").click()
        target = browser.downloads / f"{job}.zip"
        wait_for(target.exists, what="the downloaded zip")
        time.sleep(0.5)  # Chromium renames the .crdownload when complete
        names = zipfile.ZipFile(target).namelist()
        assert "history.csv" in names and "best.txt" in names, names
        assert_same_origin(browser, c)
    finally:
        c.close()


def test_dashboard_with_closed_reads_asks_for_the_token(tmp_path, browser):
    """With --closed-reads the page says that reads need the token; once it is typed in,
    the job list appears and the job's stream opens (EventSource with access_token);
    a job that is not placed yet says why when the API tells."""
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
        open_job_from_list(browser, c, job)
        wait_for(
            lambda: browser.execute_script(
                "return document.getElementById('job-status').textContent.includes('queued')"
            ),
            what="the job panel",
        )
        wait_for(
            lambda: browser.execute_script("return state.source && state.source.readyState"),
            what="the stream to open",
        )
        assert browser.execute_script("return state.source && state.source.readyState") == 1
        placement = c.get(f"/api/v1/jobs/{job}", headers=c.headers()).json().get("placement")
        if placement:  # the API's reason, where this coordinator gives one
            wait_for(
                lambda: placement in browser.find_element("id", "job-placement").text,
                what="the placement reason",
            )
        assert shown(browser, "cancel")
    finally:
        c.close()
