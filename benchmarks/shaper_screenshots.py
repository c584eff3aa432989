#!/usr/bin/env python
"""Screenshots of the loop shaper's views for docs/shaper.md (headless Chromium).

Usage::

    python benchmarks/shaper_screenshots.py [--out docs/images]

Writes, for the ``force_nonlinear`` design with the thesis's G (4.54) / F (4.55):
``shaper_nichols.png`` (bounds, L0, the cursor readout and the margins readout),
``shaper_candidates.png`` (two stored candidate loops overlaid, dashed, with their
legend, and a 5 ms delay in the current G), ``shaper_bode.png`` (the Bode view with the
candidates), ``shaper_closed.png``, ``shaper_steps.png``, ``shaper_prefilter.png`` and
``shaper_rig.png`` (these four with the thesis pair again).  Each PNG is checked to
stay under 200 kB.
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

#: largest PNG written, bytes
MAX_PNG = 200_000


def _idle(driver, after: int = 0, timeout: float = 30.0) -> None:
    body = driver.find_element("tag name", "body")
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if int(body.get_attribute("data-evals") or 0) > after and \
                body.get_attribute("data-busy") == "0":
            time.sleep(0.3)
            if body.get_attribute("data-busy") == "0":
                return
        time.sleep(0.1)
    raise SystemExit("the page did not become idle")


def _evals(driver) -> int:
    return int(driver.find_element("tag name", "body").get_attribute("data-evals") or 0)


def _set(driver, element_id: str, value: str) -> None:
    """Type a value into a field and fire its change event (one edit)."""
    n = _evals(driver)
    driver.execute_script("const e = document.getElementById(arguments[0]); e.value = "
                          "arguments[1]; e.dispatchEvent(new Event('change'));",
                          element_id, value)
    _idle(driver, n)


def _hover_l0(driver, fraction: float) -> None:
    """Move the mouse onto the L0 curve's point at `fraction` of its length."""
    from selenium.webdriver import ActionChains

    svg = driver.find_element("id", "nichols-svg")
    x, y = driver.execute_script(
        "const p = document.getElementById('l0-curve');"
        "const q = p.getPointAtLength(p.getTotalLength() * arguments[0]); return [q.x, q.y];",
        fraction)
    w = svg.size["width"]
    h = svg.size["height"]
    ActionChains(driver).move_to_element_with_offset(svg, int(x - w / 2), int(y - h / 2)) \
        .perform()
    time.sleep(0.2)


def _shot(driver, out: Path, name: str) -> None:
    """A screenshot as a 256-colour PNG (a fraction of the size, text stays sharp)."""
    import io

    from PIL import Image

    path = out / f"shaper_{name}.png"
    img = Image.open(io.BytesIO(driver.get_screenshot_as_png())).convert("RGB")
    img.quantize(colors=256, method=Image.Quantize.MEDIANCUT).save(path, optimize=True)
    size = path.stat().st_size
    if size > MAX_PNG:
        raise SystemExit(f"{path} is {size} bytes, over {MAX_PNG}")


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
              "--window-size=1400,1000", "--hide-scrollbars"):
        opts.add_argument(a)
    driver = webdriver.Chrome(service=Service(shutil.which("chromedriver")), options=opts)
    try:
        driver.get(h.url)
        _idle(driver)
        _hover_l0(driver, 0.45)
        _shot(driver, out, "nichols")
        # two candidates: the thesis G, then 4 dB more gain; then a 5 ms delay
        driver.find_element("id", "cand-store").click()
        gain = float(driver.find_element("id", "G-gain-db").get_attribute("value"))
        _set(driver, "G-gain-db", f"{gain + 4:.3f}")
        driver.find_element("id", "cand-store").click()
        _set(driver, "G-delay", "5")
        _hover_l0(driver, 0.55)
        _shot(driver, out, "candidates")
        for tab, action in (("bode", None), ("closed", None), ("steps", None),
                            ("prefilter", None), ("rig", "rig-run")):
            if tab == "closed":                 # the thesis pair again for the rest
                n = _evals(driver)
                driver.find_element("id", "use-thesis").click()
                _idle(driver, n)
            driver.find_element("css selector", f"#tabs button[data-tab={tab}]").click()
            if action:
                driver.find_element("id", action).click()
            time.sleep(0.5)
            _idle(driver)
            if tab == "rig":
                end = time.monotonic() + 30
                while "done" not in driver.find_element("id", "rig-status").text:
                    if time.monotonic() > end:
                        raise SystemExit("rig run did not finish")
                    time.sleep(0.1)
                time.sleep(0.3)
            _shot(driver, out, tab)
        errors = [e for e in driver.get_log("browser") if e.get("level") == "SEVERE"]
        if errors:
            raise SystemExit(f"console errors: {errors[:3]}")
    finally:
        driver.quit()
        h.stop()
    for p in sorted(out.glob("shaper_*.png")):
        print(f"wrote {p.relative_to(ROOT) if p.is_relative_to(ROOT) else p} "
              f"({p.stat().st_size // 1000} kB)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
