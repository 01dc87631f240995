"""Screenshots of scene viewer pages for the docs (docs/figures/view-*.png).

    cftraj simulate --out /tmp/syn41 --clips 200 --scenarios intersection --seed 41
    cftraj view --compare cv,cs-lstm,cf-lstm --pretrained --dataset synthetic \
        --data-dir /tmp/syn41 --split intersection --out /tmp/intersection.html
    cftraj view --model cv-sampled --dataset ethucy --data-dir ../shared/data/ethucy \
        --split zara1 --out /tmp/zara1.html
    python benchmarks/release/view_screenshots.py /tmp/intersection.html:2.0 \
        /tmp/zara1.html:2.4 --out docs/figures

Each argument is ``PAGE[:SECONDS]``: the page is opened in headless Chromium (the
system's ``chromium``, driven by Playwright), its slider set that many seconds into the
future (default: the last observed step), and the window written as
``OUT/view-STEM.png``.
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("pages", nargs="+", help="PAGE[:SECONDS] (an .html cftraj view wrote)")
    ap.add_argument("--out", type=Path, required=True, help="folder of the screenshots")
    ap.add_argument("--size", default="1400x860", help="viewport, WIDTHxHEIGHT")
    ap.add_argument("--browser", default=shutil.which("chromium"), help="chromium's path")
    args = ap.parse_args()
    if not args.browser:
        raise SystemExit("no chromium on PATH (apt-get install chromium), or give --browser")
    from playwright.sync_api import sync_playwright

    width, height = (int(v) for v in args.size.lower().split("x"))
    args.out.mkdir(parents=True, exist_ok=True)
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=args.browser, args=["--no-sandbox"])
        page = browser.new_page(viewport={"width": width, "height": height})
        for item in args.pages:
            path, _, seconds = item.partition(":")
            page.goto(Path(path).resolve().as_uri())
            page.wait_for_function("Number(document.body.dataset.drawn) >= 1")
            if seconds:
                dt, h = page.evaluate("[window.cftrajView.data.dt, window.cftrajView.data.n_hist]")
                page.fill("#time", str(h - 1 + round(float(seconds) / dt)))
            shot = args.out / f"view-{Path(path).stem}.png"
            page.screenshot(path=str(shot))
            print(f"wrote {shot}")
        browser.close()


if __name__ == "__main__":
    main()
