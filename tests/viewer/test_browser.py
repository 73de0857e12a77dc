"""The view's pages in a real browser: one headless Chromium (skipped where none is
installed) driven over the DevTools protocol on a pipe (``--remote-debugging-pipe``: JSON
messages ending in NUL on file descriptors 3 and 4, no WebSocket, nothing to install) loads
the pages of ADAM, the flexible Panda and ADAM with steel rods in the beam field, and finds no
console error, no exception and no network request; from the page's plotly data, the number of
links, joints and beam nodes and the wall, counted here from the arm files. A screenshot of
each is kept under pytest's ``tmp_path`` (``<tmp_path>/<arm>.png``)."""

from __future__ import annotations

import base64
import json
import os
import select
import shutil
import subprocess
import time
from pathlib import Path
from typing import Any

import pytest
import yaml

import modelgen
from modelgen.model import catalogue

BROWSER = shutil.which("chromium") or shutil.which("chromium-browser")
pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(BROWSER is None, reason="no chromium on PATH")]
TIMEOUT = 60.0


class DevTools:
    """A headless Chromium and its DevTools protocol on a pipe (one page, flat session)."""

    def __init__(self, profile: Path):
        to_child_r, self._to_child = os.pipe()
        self._from_child, from_child_w = os.pipe()

        def fds() -> None:  # in the child: the pipe ends as descriptors 3 and 4
            a, b = os.dup(to_child_r), os.dup(from_child_w)
            os.dup2(a, 3)
            os.dup2(b, 4)

        self.proc = subprocess.Popen(
            [BROWSER, "--headless", "--no-sandbox", "--disable-gpu", "--use-angle=swiftshader",
             "--enable-unsafe-swiftshader", "--remote-debugging-pipe", "--no-first-run",
             f"--user-data-dir={profile}", "--window-size=800,600", "about:blank"],
            preexec_fn=fds, close_fds=False, stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL)
        os.close(to_child_r)
        os.close(from_child_w)
        self._buffer = b""
        self._id = 0
        self.events: list[dict[str, Any]] = []
        target = self.call("Target.createTarget", {"url": "about:blank"})["targetId"]
        self.session = self.call("Target.attachToTarget",
                                 {"targetId": target, "flatten": True})["sessionId"]
        for domain in ("Page", "Runtime", "Log", "Network"):
            self.call(f"{domain}.enable", session=True)

    def _read(self, deadline: float) -> dict[str, Any]:
        while b"\0" not in self._buffer:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([self._from_child], [], [], left)[0]:
                raise TimeoutError("no answer from the browser")
            chunk = os.read(self._from_child, 1 << 20)
            if not chunk:
                raise RuntimeError("the browser closed the pipe")
            self._buffer += chunk
        message, _, self._buffer = self._buffer.partition(b"\0")
        return json.loads(message)

    def call(self, method: str, params: dict | None = None, session: bool = False) -> Any:
        self._id += 1
        message: dict[str, Any] = {"id": self._id, "method": method, "params": params or {}}
        if session:
            message["sessionId"] = self.session
        os.write(self._to_child, json.dumps(message).encode() + b"\0")
        deadline = time.monotonic() + TIMEOUT
        while True:
            answer = self._read(deadline)
            if answer.get("id") == self._id:
                assert "error" not in answer, answer
                return answer["result"]
            self.events.append(answer)

    def evaluate(self, expression: str) -> Any:
        result = self.call("Runtime.evaluate", {"expression": expression,
                                                "returnByValue": True}, session=True)
        assert "exceptionDetails" not in result, result
        return result["result"].get("value")

    def close(self) -> None:
        try:
            self.call("Browser.close")
        except (RuntimeError, TimeoutError, OSError):
            pass
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
        os.close(self._to_child)
        os.close(self._from_child)


def _expected(data: dict) -> dict[str, int]:
    """Links (elastic links and offsets that move the frame), joints and beam nodes counted
    from an arm file's chain."""
    chain = data["chain"]
    elastic = [e for e in chain if e.get("type") == "elastic_link"]
    offsets = [e for e in chain if e.get("type") == "offset" and any(e.get("translation", []))]
    nodes = sum(e.get("elements", 0) for e in elastic if "density" in e)
    return {"links": len(elastic) + len(offsets), "joints":
            sum(e.get("type") == "joint" for e in chain), "nodes": nodes}


def _adam_rods() -> dict:
    """ADAM with steel rods (density, diameter) in the beam field, 2 elements per link."""
    data = yaml.safe_load((catalogue.ARMS_DIR / "adam.yaml").read_text())
    data["field"] = "beam"
    for element in data["chain"]:
        if element.get("type") == "elastic_link":
            element.update(density=7850.0, diameter=0.02, elements=2)
    return data


PAGE = """(() => {
  const gd = document.getElementById('modelgen-view');
  const scene = document.getElementById('modelgen-scene');
  if (!gd || !gd.data || !gd._fullLayout || !scene || document.readyState !== 'complete')
    return null;
  const kinds = gd.data.map(t => (t.meta || {}).kind);
  const joints = gd.data.find(t => (t.meta || {}).kind === 'joints');
  const nodes = gd.data.find(t => (t.meta || {}).kind === 'nodes');
  const links = gd.data.filter(t => (t.meta || {}).kind === 'link'
                               && !t.meta.link.endsWith('(rigid part)'));
  return {links: links.length, joints: joints.x.length,
          nodes: nodes.x.length, wall: kinds.includes('wall'),
          canvas: document.querySelectorAll('#modelgen-view canvas').length,
          summary: JSON.parse(scene.textContent)};
})()"""


def test_the_pages_open_offline_and_hold_the_arm(tmp_path: Path) -> None:
    arms = {"adam": yaml.safe_load((catalogue.ARMS_DIR / "adam.yaml").read_text()),
            "panda-flex": yaml.safe_load((catalogue.ARMS_DIR / "panda-flex.yaml").read_text()),
            "adam-rods": _adam_rods()}
    pages = {}
    for name, data in arms.items():
        arm = (modelgen.load_arm(catalogue.ARMS_DIR / f"{name}.yaml") if name != "adam-rods"
               else modelgen.arm_from_dict(data))
        pages[name] = tmp_path / f"{name}.html"
        pages[name].write_text(modelgen.view(arm, modes=1 if name == "adam" else 0))
    browser = DevTools(tmp_path / "profile")
    try:
        for name, path in pages.items():
            browser.events.clear()
            browser.call("Page.navigate", {"url": path.as_uri()}, session=True)
            deadline = time.monotonic() + TIMEOUT
            found = None
            while found is None and time.monotonic() < deadline:
                time.sleep(0.2)
                found = browser.evaluate(PAGE)
            assert found is not None, f"{name}: the plot never drew"
            shot = browser.call("Page.captureScreenshot", {"format": "png"}, session=True)
            (tmp_path / f"{name}.png").write_bytes(base64.b64decode(shot["data"]))
            expected = _expected(arms[name])
            assert found["links"] == expected["links"] == found["summary"]["links"], name
            assert found["joints"] == expected["joints"] == found["summary"]["joints"], name
            assert found["nodes"] == expected["nodes"], name
            assert found["wall"] and found["canvas"] > 0, name
            methods = [e.get("method") for e in browser.events]
            errors = [e for e in browser.events
                      if e.get("method") == "Runtime.exceptionThrown"
                      or (e.get("method") == "Runtime.consoleAPICalled"
                          and e["params"]["type"] == "error")
                      or (e.get("method") == "Log.entryAdded"
                          and e["params"]["entry"]["level"] == "error")]
            assert not errors, (name, errors[:3])
            requests = [e["params"]["request"]["url"] for e in browser.events
                        if e.get("method") == "Network.requestWillBeSent"]
            assert [u for u in requests if not u.startswith(("file:", "data:"))] == [], name
            assert "Page.loadEventFired" in methods, name
    finally:
        browser.close()
    assert all((tmp_path / f"{name}.png").stat().st_size > 10_000 for name in pages)


def test_the_still_is_a_png_of_the_view(tmp_path: Path, capsys) -> None:
    """``modelgen view --png``: a PNG of the window's size, larger than a blank window's
    (over 30 kB: the plot drawn), kept at ``<tmp_path>/adam.png``."""
    import struct

    from modelgen.cli import main
    from modelgen.viewer.still import WINDOW

    png = tmp_path / "adam.png"
    assert main(["view", str(catalogue.ARMS_DIR / "adam.yaml"), "-o",
                 str(tmp_path / "adam.html"), "--png", str(png)]) == 0
    data = png.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    assert struct.unpack(">II", data[16:24]) == WINDOW
    assert len(data) > 30_000 and f"wrote {png}" in capsys.readouterr().out
