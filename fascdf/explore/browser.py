"""Headless Chromium through Selenium, for the page's tests, the benchmark and the docs'
screenshots: Debian's `chromium` and `chromium-driver` (what `.ci/run` installs), named
explicitly so that Selenium never looks for, or downloads, a browser or a driver of its own."""
from __future__ import annotations

import os
import shutil
from typing import Any

BROWSERS = ("chromium", "chromium-browser")
DRIVERS = ("chromedriver",)


class BrowserMissing(RuntimeError):
    """No headless browser here: the message names the package to install."""


def find_browser() -> tuple[str, str]:
    """(chromium, chromedriver) paths; BrowserMissing naming the Debian package that is missing."""
    try:
        import selenium  # noqa: F401
    except ImportError:
        raise BrowserMissing("selenium is not installed (pip install -e \".[test]\")") from None
    browser = next((path for name in BROWSERS if (path := shutil.which(name))), None)
    if browser is None:
        raise BrowserMissing("the Debian package chromium is not installed (apt-get install chromium "
                             "chromium-driver; .ci/run installs them)")
    driver = next((path for name in DRIVERS if (path := shutil.which(name))), None)
    if driver is None:
        raise BrowserMissing("the Debian package chromium-driver is not installed (apt-get install chromium-driver; "
                             ".ci/run installs it)")
    return browser, driver


def start_browser(width: int = 1400, height: int = 1000) -> Any:
    """A headless Chromium (selenium WebDriver) that keeps the page's console messages."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    browser, driver = find_browser()
    options = webdriver.ChromeOptions()
    options.binary_location = browser
    for argument in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                     "--disable-extensions", "--no-first-run", "--disable-background-networking",
                     f"--window-size={width},{height}", "--force-device-scale-factor=1"):
        options.add_argument(argument)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    os.environ.setdefault("SE_AVOID_STATS", "true")   # Selenium Manager is never run, and sends nothing
    return webdriver.Chrome(options=options, service=Service(executable_path=driver))


def console_errors(driver: Any) -> list[str]:
    """The page's console messages of level SEVERE (errors, failed loads) since the last call."""
    return [entry["message"] for entry in driver.get_log("browser") if entry.get("level") == "SEVERE"]


def wait_idle(driver: Any, timeout: float = 30.0, run_other_than: str | None = None) -> None:
    """Until the page says idle (document.body.dataset.state), with a run other than `run_other_than`."""
    from selenium.webdriver.support.ui import WebDriverWait

    def done(d: Any) -> bool:
        state, run = d.execute_script("return [document.body.dataset.state, document.body.dataset.run || null]")
        return state == "idle" and (run_other_than is None or run != run_other_than)

    WebDriverWait(driver, timeout, poll_frequency=0.02).until(done)
