"""A real headless Chromium (Debian's `chromium` + `chromium-driver`) for the viewer tests, on loopback only."""

from __future__ import annotations

import io
import shutil
import time

import numpy as np
import pytest

CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync",
                  # WebGL through SwiftShader (no GPU here); Chromium wants this said outright
                  "--enable-unsafe-swiftshader", "--window-size=1280,900")

OVERLAYS_JS = """
const canvas = document.querySelector('canvas');
if (!canvas) return null;
const box = r => [r.left, r.top, r.right, r.bottom];
const overlays = [];
const c = canvas.getBoundingClientRect(), area = c.width * c.height;
for (const el of document.querySelectorAll('body *')) {
  const style = getComputedStyle(el);
  if (el === canvas || !['absolute', 'fixed'].includes(style.position) || style.visibility === 'hidden') continue;
  const r = el.getBoundingClientRect();
  // panels and notes, not the full-window layers the viewer stacks over its canvas
  if (r.width > 24 && r.height > 24 && r.width * r.height < 0.5 * area && !el.contains(canvas)) overlays.push(box(r));
}
return {canvas: box(canvas.getBoundingClientRect()), overlays: overlays, dpr: window.devicePixelRatio};
"""


class Page:
    """One loaded page: its screenshot and the canvas region not covered by the side panel or notes."""

    def __init__(self, png: bytes, layout: dict):
        from PIL import Image

        self.png = png
        self.layout = layout
        self.rgb = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(np.int16)
        scale = float(layout["dpr"])
        mask = np.zeros(self.rgb.shape[:2], dtype=bool)
        l, t, r, b = (int(round(v * scale)) for v in layout["canvas"])
        mask[max(t, 0):b, max(l, 0):r] = True
        for l, t, r, b in layout["overlays"]:
            mask[max(int(t * scale), 0):int(b * scale) + 1, max(int(l * scale), 0):int(r * scale) + 1] = False
        self.view = mask
        """(H,W) pixels of the 3D view itself."""

    def count(self, rgb, tolerance: int = 45) -> int:
        """Pixels of the 3D view within `tolerance` of colour `rgb` in every channel."""
        near = (np.abs(self.rgb - np.asarray(rgb, dtype=np.int16)) <= tolerance).all(axis=2)
        return int((near & self.view).sum())

    def drawn_fraction(self) -> float:
        """Share of the 3D view that is not the white background."""
        return float(((self.rgb < 235).any(axis=2) & self.view).sum() / max(self.view.sum(), 1))


class Browser:
    def __init__(self, driver):
        self.driver = driver

    def open(self, url: str, timeout: float = 60.0) -> None:
        self.driver.get(url)
        deadline = time.monotonic() + timeout
        while self.driver.execute_script("return !!document.querySelector('canvas')") is not True:
            if time.monotonic() > deadline:
                raise AssertionError(f"no canvas on {url} after {timeout} s")
            time.sleep(0.25)

    def page(self, settle: float = 1.0, steady: bool = True, timeout: float = 30.0) -> Page:
        """The page after `settle` seconds; with `steady`, once two screenshots half a second apart agree
        (the viewer fades its scene in, and messages take a moment to arrive)."""
        time.sleep(settle)
        shot = self.driver.get_screenshot_as_png()
        deadline = time.monotonic() + timeout
        while steady and time.monotonic() < deadline:
            time.sleep(0.5)
            again = self.driver.get_screenshot_as_png()
            if again == shot:
                break
            shot = again
        layout = self.driver.execute_script(OVERLAYS_JS)
        assert layout is not None, "the page has no canvas"
        return Page(shot, layout)


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    chromium, driver_path = shutil.which("chromium"), shutil.which("chromedriver")
    if chromium is None or driver_path is None:
        pytest.skip("chromium is not installed (apt-get install chromium chromium-driver)")
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = chromium
    for flag in CHROMIUM_FLAGS:
        options.add_argument(flag)
    options.add_argument(f"--user-data-dir={tmp_path_factory.mktemp('chromium-profile')}")
    driver = webdriver.Chrome(options=options, service=Service(driver_path))
    driver.set_page_load_timeout(60)
    try:
        yield Browser(driver)
    finally:
        driver.quit()


@pytest.fixture
def free_port():
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]
