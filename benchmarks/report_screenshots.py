#!/usr/bin/env python
"""Screenshots of the reproduce report for docs/reproduce.md (headless Chromium).

Usage::

    python benchmarks/report_screenshots.py [--from DIR] [--out docs/images]

Runs ``hydroqft reproduce --quick`` into a temporary folder (or reads the report of an
earlier run with ``--from DIR``), opens its ``report.html`` in headless Chromium and
writes ``report_verdict.png`` (the headline above the verdict table),
``report_controllers.png`` (the position loop's controller table: gain, zeros and poles
of the thesis's and the kept G/F), ``report_scenario.png`` (the Fig. 5.7 scenario figure
with its Tu/Tl envelope) and ``report_nichols.png`` (the position loop's Nichols chart).
Each is a 256-colour PNG checked to stay under 250 kB.
"""

from __future__ import annotations

import argparse
import io
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

#: largest PNG written, bytes
MAX_PNG = 250_000


def _image(driver, element):
    from PIL import Image

    driver.execute_script("arguments[0].scrollIntoView({block: 'start'});", element)
    return Image.open(io.BytesIO(element.screenshot_as_png)).convert("RGB")


def _stack(images):
    """Images one under the other on white, left-aligned, 8 px apart."""
    from PIL import Image

    w = max(i.width for i in images)
    h = sum(i.height for i in images) + 8 * (len(images) - 1)
    out = Image.new("RGB", (w, h), "white")
    y = 0
    for i in images:
        out.paste(i, (0, y))
        y += i.height + 8
    return out


def _save(img, path: Path) -> None:
    """As a 256-colour PNG (a fraction of the size, text stays sharp)."""
    from PIL import Image

    img.quantize(colors=256, method=Image.Quantize.MEDIANCUT).save(path, optimize=True)
    size = path.stat().st_size
    if size > MAX_PNG:
        raise SystemExit(f"{path} is {size} bytes, over {MAX_PNG}")


def _figure(driver, caption_start: str):
    """The <figure> whose caption starts with ``caption_start``."""
    for f in driver.find_elements("css selector", "figure"):
        if f.find_element("css selector", "figcaption").text.startswith(caption_start):
            return f
    raise SystemExit(f"no figure captioned {caption_start!r} in the report")


def _shots(report: Path, out: Path) -> None:
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
              "--window-size=1200,1600", "--hide-scrollbars"):
        opts.add_argument(a)
    driver = webdriver.Chrome(service=Service(shutil.which("chromedriver")), options=opts)
    try:
        driver.get(report.resolve().as_uri())
        css = driver.find_element
        _save(_stack([_image(driver, css("css selector", "h2#verdict")),
                      _image(driver, css("css selector", "p.headline")),
                      _image(driver, css("css selector", "table.verdict"))]),
              out / "report_verdict.png")
        tables = driver.find_elements("css selector", "table.controllers")
        table = next(t for t in tables if t.find_element(
            "xpath", "preceding::h3[1]").text.startswith("position"))
        _save(_stack([_image(driver, table.find_element("xpath", "preceding::h3[1]")),
                      _image(driver, table)]), out / "report_controllers.png")
        _save(_image(driver, _figure(driver, "fig5.7:")), out / "report_scenario.png")
        _save(_image(driver, _figure(driver, "Nichols chart, position")),
              out / "report_nichols.png")
        errors = [e for e in driver.get_log("browser") if e.get("level") == "SEVERE"]
        if errors:
            raise SystemExit(f"console errors: {errors[:3]}")
    finally:
        driver.quit()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "docs" / "images"))
    ap.add_argument("--from", dest="from_dir", default=None,
                    help="an earlier reproduce run's output folder (default: run --quick)")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        run_dir = Path(args.from_dir) if args.from_dir else Path(tmp) / "run"
        if not args.from_dir:
            subprocess.run([sys.executable, "-m", "hydroqft", "reproduce", "--quick",
                            "--out", str(run_dir)], check=True, stdout=subprocess.DEVNULL)
        report = run_dir / "report.html"
        if not report.is_file():
            raise SystemExit(f"no report.html in {run_dir}: run hydroqft reproduce first")
        _shots(report, out)
    for p in sorted(out.glob("report_*.png")):
        print(f"wrote {p.relative_to(ROOT) if p.is_relative_to(ROOT) else p} "
              f"({p.stat().st_size // 1000} kB)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
