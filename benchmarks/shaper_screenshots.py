#!/usr/bin/env python
"""Screenshots of the loop shaper's main views for docs/shaper.md (headless Chromium).

Usage::

    python benchmarks/shaper_screenshots.py [--out docs/images]

Writes ``shaper_nichols.png``, ``shaper_closed.png``, ``shaper_steps.png``,
``shaper_prefilter.png`` and ``shaper_rig.png`` for the ``force_nonlinear`` design with
the thesis's G (4.54) / F (4.55).
"""

from __future__ import annotations

import argparse
import shutil
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from hydroqft.shaper import serve  # noqa: E402


def _idle(driver, timeout: float = 30.0) -> None:
    body = driver.find_element("tag name", "body")
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if body.get_attribute("data-evals") not in (None, "0") and \
                body.get_attribute("data-busy") == "0":
            time.sleep(0.3)
            if body.get_attribute("data-busy") == "0":
                return
        time.sleep(0.1)
    raise SystemExit("the page did not become idle")


def main() -> int:
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "docs" / "images"))
    ap.add_argument("--design", default="force_nonlinear")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    h = serve(args.design)
    opts = webdriver.ChromeOptions()
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
              "--window-size=1400,900", "--hide-scrollbars"):
        opts.add_argument(a)
    driver = webdriver.Chrome(service=Service(shutil.which("chromedriver")), options=opts)
    try:
        driver.get(h.url)
        _idle(driver)
        driver.save_screenshot(str(out / "shaper_nichols.png"))
        for tab, action in (("closed", None), ("steps", None), ("prefilter", None),
                            ("rig", "rig-run")):
            driver.find_element("css selector", f"#tabs button[data-tab={tab}]").click()
            if action:
                driver.find_element("id", action).click()
            time.sleep(0.5)
            _idle(driver)
            if tab == "rig":
                end = time.monotonic() + 20
                while "done" not in driver.find_element("id", "rig-status").text:
                    if time.monotonic() > end:
                        raise SystemExit("rig run did not finish")
                    time.sleep(0.1)
                time.sleep(0.3)
            driver.save_screenshot(str(out / f"shaper_{tab}.png"))
    finally:
        driver.quit()
        h.stop()
    for p in sorted(out.glob("shaper_*.png")):
        print(f"wrote {p}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
