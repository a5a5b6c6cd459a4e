"""Measure report.html and take the screenshots of docs/report.md.

    python tools/report_pages.py time [SCENARIO ...] [--tuning]
        the time to build and write the simulate page of each scenario (default:
        paper, paper-calibrated), the median of 5, and the page's size; with
        --tuning also the page of a 60-evaluation optimize and of a 12 x 3 pareto
    python tools/report_pages.py shot PAGE.html OUT.png [--at 0.4]
        open the page in headless Chromium (/usr/bin/chromium, driven by
        playwright), move the arm's slider to that fraction of the run, and
        save a full-page screenshot (128 colours: a third of the bytes, the same picture)

Needs ``pip install "imptune[report]" playwright`` and Debian's chromium.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run"]  # fmt: skip


def _timed(label: str, *args, **kwargs) -> None:
    """Median of 5 writes of ``write_report(folder, *args, **kwargs)``, and the page's size."""
    from imptune.report import write_report

    with tempfile.TemporaryDirectory() as tmp:
        times = []
        for _ in range(5):
            t0 = time.perf_counter()
            [path] = write_report(tmp, *args, **kwargs)
            times.append(time.perf_counter() - t0)
        size = path.stat().st_size
    took = statistics.median(times)
    print(f"{label}: report.html {size / 1e6:.2f} MB, written in {took:.2f} s "
          f"(median of 5; min {min(times):.2f} s)")  # fmt: skip


def time_pages(scenarios: list[str], tuning: bool) -> None:
    import imptune
    from imptune.safety import screen
    from imptune.scenario import as_scenario
    from imptune.tuning import TuningSettings, tune
    from imptune.tuning.pareto import pareto_front

    for name in scenarios:
        r = imptune.simulate(name)
        _timed(f"simulate {name} ({r.t.size} steps)", "simulate", r, screen=screen(r))
        if not tuning:
            continue
        sc = as_scenario(name)
        t = tune(sc, TuningSettings.from_scenario(sc, evals=60), progress=False)
        _timed(f"optimize {name} (60 evaluations)", "tuning", t)
        pr = pareto_front(sc, pop_size=12, generations=3)
        # the pareto page simulates its pick once: that run is part of the time
        _timed(f"pareto {name} (36 runs)", "pareto", pr, "position-limit")


def shot(page: Path, out: Path, at: float | None) -> None:
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=ARGS)
        tab = browser.new_page(viewport={"width": 1280, "height": 900})
        errors: list[str] = []
        tab.on("pageerror", lambda e: errors.append(str(e)))
        tab.goto(page.resolve().as_uri())
        tab.evaluate("window.imptuneReport.ready")
        if at is not None and tab.locator("#arm").count():
            rail = tab.locator("#arm .slider-rail-rect")
            rail.scroll_into_view_if_needed()
            box = rail.bounding_box()
            tab.mouse.click(box["x"] + at * box["width"], box["y"] + box["height"] / 2)
            tab.wait_for_timeout(800)
            tab.evaluate("window.scrollTo(0, 0)")
        tab.wait_for_timeout(500)
        tab.screenshot(path=str(out), full_page=True)
        browser.close()
    if errors:
        raise SystemExit(f"{page}: script errors {errors}")
    from PIL import Image

    image = Image.open(out).convert("RGB")
    image.quantize(colors=128, method=Image.Quantize.MEDIANCUT).save(out, optimize=True)
    print(f"{out}: {out.stat().st_size / 1e3:.0f} kB")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="what", required=True)
    t = sub.add_parser("time")
    t.add_argument("scenarios", nargs="*", default=["paper", "paper-calibrated"])
    t.add_argument("--tuning", action="store_true", help="also an optimize and a pareto page")
    s = sub.add_parser("shot")
    s.add_argument("page", type=Path)
    s.add_argument("out", type=Path)
    s.add_argument("--at", type=float, default=0.4, help="slider position, 0-1")
    a = ap.parse_args()
    if a.what == "time":
        time_pages(a.scenarios, a.tuning)
    else:
        shot(a.page, a.out, a.at)


if __name__ == "__main__":
    main()
