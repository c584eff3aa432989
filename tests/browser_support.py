"""Headless Chromium for the browser tests (report, loop shaper): the system browser and
chromedriver, found once, and one way to start them.

Outside CI a machine without them skips the browser modules; under CI (``CI`` set) a
missing browser fails them (``.ci/run`` installs Debian's chromium and chromium-driver)."""

from __future__ import annotations

import contextlib
import os
import shutil
from collections.abc import Iterator
from typing import Any

import pytest

CHROMEDRIVER = shutil.which("chromedriver")
CHROMIUM = next((p for p in (shutil.which(n) for n in ("chromium", "chromium-browser",
                                                        "google-chrome")) if p), None)
IN_CI = os.environ.get("CI", "").lower() not in ("", "0", "false", "no")

try:
    import selenium  # noqa: F401
    HAVE_SELENIUM = True
except ImportError:
    HAVE_SELENIUM = False

AVAILABLE = bool(CHROMEDRIVER and CHROMIUM and HAVE_SELENIUM)


def skip_module_without_browser() -> None:
    """Skip the calling test module where no browser is installed, except under CI."""
    if not AVAILABLE and not IN_CI:
        pytest.skip("headless Chromium, chromedriver or selenium missing (CI installs them)",
                    allow_module_level=True)


@contextlib.contextmanager
def chrome(width: int = 1400, height: int = 1000, extra: tuple[str, ...] = ()
           ) -> Iterator[Any]:
    """A headless Chromium driver of a ``width`` x ``height`` window, with the console's
    messages logged, quit on exit."""
    if not AVAILABLE:
        pytest.fail("CI is set but chromium/chromedriver/selenium is missing: install "
                    "chromium chromium-driver (see .ci/run)")
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
              f"--window-size={width},{height}", "--no-first-run", "--disable-extensions",
              "--disable-background-networking", "--disable-component-update",
              "--disable-sync", "--disable-default-apps", *extra):
        opts.add_argument(a)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=opts)
    driver.set_page_load_timeout(30)
    try:
        yield driver
    finally:
        driver.quit()
