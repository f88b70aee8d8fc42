"""The report as a person sees it: headless Chromium loads report.html from disk.

Driven over the Chrome DevTools protocol (``--remote-debugging-pipe``: JSON messages,
NUL-terminated, on file descriptors 3 and 4): no request leaves the file, no console
message or exception of level error, every image decodes to a real size, the page opens
with the summary table, every contents link has its target, and a screenshot is saved.
"""
from __future__ import annotations

import base64
import fcntl
import json
import os
import select
import shutil
import subprocess
import tempfile
import time

import pytest

from auvtrack.cli import main

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="Chromium is not installed "
                                "(.ci/run installs the Debian package 'chromium')")
FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--remote-debugging-pipe")


def _above_9(fd: int) -> int:
    high = fcntl.fcntl(fd, fcntl.F_DUPFD_CLOEXEC, 10)
    os.close(fd)
    return high


class DevTools:
    """A minimal CDP client over the pipe: ``call`` waits for its reply, events are kept."""

    def __init__(self, profile: str):
        to_chrome_r, self._to_chrome = os.pipe()
        self._from_chrome, from_chrome_w = os.pipe()
        # the child's ends above 9, so that moving them to 3 and 4 overwrites neither
        to_chrome_r, from_chrome_w = (_above_9(to_chrome_r), _above_9(from_chrome_w))
        cmd = " ".join([CHROMIUM, *FLAGS, f"--user-data-dir={profile}"])
        self.proc = subprocess.Popen(
            ["bash", "-c", f"exec {cmd} 3<&{to_chrome_r} 4>&{from_chrome_w} "
                         f"{to_chrome_r}<&- {from_chrome_w}>&-"],
            pass_fds=(to_chrome_r, from_chrome_w), stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL)
        os.close(to_chrome_r)
        os.close(from_chrome_w)
        self._buf, self._id, self.events = b"", 0, []

    def _read(self, timeout: float) -> dict:
        deadline = time.monotonic() + timeout
        while b"\0" not in self._buf:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([self._from_chrome], [], [], left)[0]:
                raise TimeoutError("no message from Chromium")
            chunk = os.read(self._from_chrome, 1 << 20)
            if not chunk:
                raise EOFError("Chromium closed the pipe")
            self._buf += chunk
        msg, self._buf = self._buf.split(b"\0", 1)
        return json.loads(msg)

    def call(self, method: str, session: str | None = None, timeout: float = 30.0, **params):
        self._id += 1
        msg = {"id": self._id, "method": method, "params": params}
        if session:
            msg["sessionId"] = session
        os.write(self._to_chrome, json.dumps(msg).encode() + b"\0")
        while True:
            reply = self._read(timeout)
            if reply.get("id") == self._id:
                assert "error" not in reply, (method, reply["error"])
                return reply.get("result", {})
            self.events.append(reply)

    def page(self, width: int, height: int) -> str:
        """A new blank page of ``width`` x ``height`` CSS pixels, its Page, Runtime, Log and
        Network events on; returns its session id."""
        target = self.call("Target.createTarget", url="about:blank")["targetId"]
        session = self.call("Target.attachToTarget", targetId=target, flatten=True)["sessionId"]
        for domain in ("Page", "Runtime", "Log", "Network"):
            self.call(f"{domain}.enable", session)
        self.call("Emulation.setDeviceMetricsOverride", session, width=width, height=height,
                  deviceScaleFactor=1, mobile=False)
        return session

    def wait_for(self, method: str, timeout: float = 30.0) -> dict:
        for e in self.events:
            if e.get("method") == method:
                return e
        while True:
            e = self._read(timeout)
            self.events.append(e)
            if e.get("method") == method:
                return e

    def close(self):
        try:
            self.call("Browser.close", timeout=5.0)
        except Exception:
            pass
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        os.close(self._to_chrome)
        os.close(self._from_chrome)


IMAGES = """Promise.all(Array.from(document.images).map(
  img => img.decode().then(() => [img.naturalWidth, img.naturalHeight],
                           () => [0, 0])))"""
LAYOUT = """(() => {
  const h2 = Array.from(document.querySelectorAll('h2')).map(h => h.textContent);
  const summary = document.querySelector('table.summary');
  const links = Array.from(document.querySelectorAll('#contents a')).map(a => a.hash.slice(1));
  return {h2: h2, summaryRows: summary ? summary.rows.length - 1 : 0,
          summaryTop: summary ? summary.getBoundingClientRect().top : -1,
          marks: Array.from(document.querySelectorAll('td.mark')).map(td => td.textContent),
          missing: links.filter(id => !document.getElementById(id)),
          contentsLinks: links.length};
})()"""


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("browser") / "rep"
    assert main(["reproduce", "--out", str(out), "--only", "table2,saturation", "--tol", "1e-4",
                 "--no-progress"]) == 0
    return out / "report.html"


def test_report_loads_in_chromium_cleanly(report):
    with tempfile.TemporaryDirectory() as profile:
        cdp = DevTools(profile)
        try:
            session = cdp.page(width=1200, height=1100)
            cdp.call("Page.navigate", session, url=report.as_uri())
            cdp.wait_for("Page.loadEventFired")
            sizes = cdp.call("Runtime.evaluate", session, expression=IMAGES, awaitPromise=True,
                             returnByValue=True)["result"]["value"]
            layout = cdp.call("Runtime.evaluate", session, expression=LAYOUT,
                              returnByValue=True)["result"]["value"]
            shot = cdp.call("Page.captureScreenshot", session, format="png")["data"]
            (report.parent / "screenshot.png").write_bytes(base64.b64decode(shot))
        finally:
            cdp.close()
    events = cdp.events
    requests = [e["params"]["request"]["url"] for e in events
                if e.get("method") == "Network.requestWillBeSent"]
    assert requests and requests[0] == report.as_uri()
    assert all(u.startswith(("file://", "data:")) for u in requests), requests
    errors = [e for e in events if e.get("method") == "Runtime.exceptionThrown"
              or (e.get("method") == "Runtime.consoleAPICalled"
                  and e["params"]["type"] in ("error", "assert"))
              or (e.get("method") == "Log.entryAdded" and e["params"]["entry"]["level"] == "error")]
    assert not errors, errors
    assert len(sizes) == 1 and sizes[0][0] > 400 and sizes[0][1] > 200  # the §4.4 curve
    assert layout["h2"][:2] == ["Summary", "Contents"]
    assert layout["summaryRows"] == 4 and 0 < layout["summaryTop"] < 300  # Table 2 ×3, §4.4
    assert layout["marks"].count("✓ match") == 3 and layout["marks"][-1] == "– no seed value"
    assert layout["contentsLinks"] >= 5 and not layout["missing"]
    assert layout["h2"][-1] == "Files and provenance"
    png = (report.parent / "screenshot.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000
