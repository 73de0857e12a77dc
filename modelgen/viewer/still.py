"""A still of the view (``modelgen view --png``): the page opened by a headless Chromium and
its window captured, from the view's camera (:data:`~modelgen.viewer.render.CAMERA_EYE`), at
:data:`WINDOW` pixels. WebGL runs on the browser's software renderer (SwiftShader), so no GPU
is needed."""

from __future__ import annotations

import shutil
import subprocess
import tempfile
from pathlib import Path

from ..errors import ModelgenError
from ..output import check_file, write_file

#: The browsers tried, in order, and the still's size [pixels].
BROWSERS = ("chromium", "chromium-browser", "google-chrome", "chrome")
WINDOW = (1200, 900)
#: The longest a still may take [s].
TIMEOUT = 120.0
#: The browser's options: headless, software WebGL, no network, no first-run chatter.
FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--use-angle=swiftshader",
         "--enable-unsafe-swiftshader", "--no-first-run", "--no-default-browser-check",
         "--disable-extensions", "--hide-scrollbars", "--proxy-server=127.0.0.1:9",
         "--proxy-bypass-list=<-loopback>")


def find_browser() -> str | None:
    """The path of a Chromium-family browser on the PATH, or None."""
    for name in BROWSERS:
        found = shutil.which(name)
        if found:
            return found
    return None


def still(page: str, png: str | Path, *, force: bool = False) -> Path:
    """Write the still of the HTML ``page`` to ``png``; returns the path. Raises a one-line
    :class:`ModelgenError` without a browser or when it fails."""
    check_file(png, force=force, suffix=".png", what="still")
    browser = find_browser()
    if browser is None:
        raise ModelgenError(f"--png: needs a Chromium browser ({', '.join(BROWSERS)}) on the "
                            "PATH; the HTML view was written")
    with tempfile.TemporaryDirectory(prefix="modelgen-still-") as folder:
        source = Path(folder) / "view.html"
        source.write_text(page, encoding="utf-8")
        shot = Path(folder) / "view.png"
        command = [browser, *FLAGS, f"--user-data-dir={folder}/profile",
                   f"--window-size={WINDOW[0]},{WINDOW[1]}", "--virtual-time-budget=10000",
                   f"--screenshot={shot}", source.as_uri()]
        try:
            subprocess.run(command, capture_output=True, timeout=TIMEOUT, check=False)
        except (OSError, subprocess.TimeoutExpired) as exc:
            raise ModelgenError(f"--png: the browser failed ({exc})") from None
        if not shot.is_file() or shot.stat().st_size == 0:
            raise ModelgenError("--png: the browser wrote no still")
        return write_file(png, shot.read_bytes(), force=force, suffix=".png", what="still")


__all__ = ["BROWSERS", "find_browser", "still"]
