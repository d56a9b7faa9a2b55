"""The static HTML animation draws the robot in a real (headless) browser.

Headless Chromium renders the page from a file:// URL (no network) and takes a screenshot; a
page of meshcat's empty scene made the same way is the reference. The robot is "drawn" when
the screenshot has many pixels in the legs' warm colours (the right leg is orange when in
stance, salmon when swinging), which neither meshcat's blue background nor its grid has.

In CI (``CI=true``) a missing browser fails the test (``.ci/run`` installs Debian's chromium);
locally it is skipped with the install command.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from biped_pin.app.viewer import static_html, write_static_html

BROWSERS = ("chromium", "chromium-browser", "google-chrome")

#: Pixels with red at least this much above green and blue count as the right leg's colours:
#: orange (217, 84, 26) and its swing tint (240, 187, 163) both pass, blues and greys do not.
WARM_MARGIN = 40


def _browser() -> str:
    for name in BROWSERS:
        path = shutil.which(name)
        if path:
            return path
    message = "no headless browser (chromium) found; install it with: apt-get install -y chromium"
    if os.environ.get("CI", "").lower() == "true":
        pytest.fail(message)
    pytest.skip(message)


def _screenshot(browser: str, html: Path, png: Path, profile: Path) -> np.ndarray:
    from PIL import Image

    command = [
        browser,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        f"--user-data-dir={profile}",
        f"--screenshot={png}",
        "--window-size=800,600",
        "--virtual-time-budget=5000",
        html.resolve().as_uri(),
    ]
    result = subprocess.run(command, capture_output=True, text=True, timeout=180, stdin=subprocess.DEVNULL)
    assert png.exists(), f"{browser} wrote no screenshot (exit {result.returncode}): {result.stderr[-2000:]}"
    return np.asarray(Image.open(png).convert("RGB")).astype(int)


def _warm_pixels(image: np.ndarray) -> int:
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    return int(np.count_nonzero((r > g + WARM_MARGIN) & (r > b + WARM_MARGIN)))


def test_headless_browser_draws_the_walking_robot(tmp_path):
    from test_viewer import surface_trajectory

    browser = _browser()
    robot_page = write_static_html(None, surface_trajectory(), tmp_path / "gait.html")
    empty_page = tmp_path / "empty.html"
    empty_page.write_text(static_html(None, None), encoding="utf-8")
    robot = _screenshot(browser, robot_page, tmp_path / "gait.png", tmp_path / "profile-gait")
    empty = _screenshot(browser, empty_page, tmp_path / "empty.png", tmp_path / "profile-empty")
    assert robot.shape == empty.shape == (600, 800, 3)
    drawn, reference = _warm_pixels(robot), _warm_pixels(empty)
    # Measured: ~2000 warm pixels with the robot, ~40 (meshcat's red x axis) without.
    assert drawn > 500 and drawn > 10 * reference, (
        f"robot not drawn: {drawn} warm pixels with the robot vs {reference} in the empty scene "
        f"(screenshots in {tmp_path})"
    )
    changed = np.count_nonzero(np.abs(robot - empty).max(axis=2) > 30)
    assert changed > 0.05 * robot.shape[0] * robot.shape[1], f"only {changed} pixels differ from the empty scene"
