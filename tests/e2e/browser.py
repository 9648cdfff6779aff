"""A real browser for the view's tests: Debian's chromium, headless, driven by Playwright, software-rendered.

WebGL runs on SwiftShader (no GPU here); the background-networking flags keep Chromium from calling out of
this closed machine. :func:`rendered_colours` is what the tests judge a screenshot by.
"""

from __future__ import annotations

import shutil
import time
from pathlib import Path

import numpy as np

CHROMIUM_ARGS = ["--no-sandbox", "--enable-unsafe-swiftshader", "--use-angle=swiftshader", "--ignore-gpu-blocklist",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync", "--no-first-run",
                 "--disable-default-apps"]


def chromium_path() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


def colour_fraction(png: Path, rgb: tuple[int, int, int], box: tuple[float, float, float, float] = (0, 0, 1, 1),
                    tolerance: int = 40) -> float:
    """Fraction of the pixels in ``box`` (left, top, right, bottom as fractions of the image) within
    ``tolerance`` of ``rgb`` in every channel."""
    from PIL import Image

    image = np.asarray(Image.open(png).convert("RGB")).astype(int)
    h, w, _ = image.shape
    left, top, right, bottom = box
    part = image[int(top * h):int(bottom * h), int(left * w):int(right * w)]
    close = (np.abs(part - np.array(rgb)) <= tolerance).all(axis=2)
    return float(close.mean())


def screenshot_when(url: str, out: Path, ready, timeout_s: float = 150.0, size=(1600, 900),
                    period_s: float = 3.0) -> tuple[bool, float, list[str]]:
    """Load ``url``, screenshot it every ``period_s`` into ``out`` until ``ready(out)`` holds or the timeout;
    returns (ready, seconds it took, the page's console errors)."""
    from playwright.sync_api import sync_playwright

    errors: list[str] = []
    start = time.monotonic()
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium_path(), headless=True, args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport={"width": size[0], "height": size[1]})
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.goto(url)
            while time.monotonic() - start < timeout_s:
                time.sleep(period_s)
                page.screenshot(path=str(out))
                if ready(out):
                    return True, time.monotonic() - start, errors
            return False, time.monotonic() - start, errors
        finally:
            browser.close()
