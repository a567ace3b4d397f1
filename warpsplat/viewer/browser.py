"""Headless Chromium driven over the DevTools protocol (a small websocket client): open a page, wait
until a predicate holds on its screenshots, return the last one. Used by the viewer test and by
``warpsplat view --screenshot``. No downloads: the browser is the system's (Debian's ``chromium``).
"""

from __future__ import annotations

import base64
import io
import json
import os
import shutil
import socket
import subprocess
import tempfile
import time
import urllib.request
from typing import Callable, Optional

import numpy as np

CHROMIUM_CANDIDATES = ("/usr/bin/chromium", "/usr/bin/chromium-browser", "/usr/bin/google-chrome")
CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync",
                  "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--disable-dev-shm-usage",
                  "--hide-scrollbars", "--mute-audio")


# viser's notices (Mantine notifications, e.g. "Software WebGL rendering detected" under headless Chromium)
NOTICES_JS = "[...document.querySelectorAll('[class*=\"Notification-root\"]')]"
NOTICE_FADE_SECONDS = 1.0  # a dismissed notice's fade-out


def find_chromium() -> Optional[str]:
    """The path of a Chromium binary, or None."""
    env = os.environ.get("WARPSPLAT_CHROMIUM")
    for cand in ((env,) if env else ()) + CHROMIUM_CANDIDATES:
        if cand and os.path.isfile(cand) and os.access(cand, os.X_OK):
            return cand
    return shutil.which("chromium")


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port nobody listens on now."""
    with socket.socket() as s:
        s.bind((host, 0))
        return s.getsockname()[1]


class Chromium:
    """A headless Chromium with a fresh, empty profile; ``with Chromium() as b: b.screenshot(url, ...)``."""

    def __init__(self, width: int = 1280, height: int = 800, binary: Optional[str] = None):
        self.binary = binary or find_chromium()
        if self.binary is None:
            raise FileNotFoundError("no Chromium found (install Debian's 'chromium' package: make browser)")
        self.width, self.height = width, height

    def __enter__(self):
        # the profile and Chromium's own temporary files (its org.chromium.Chromium.* folders, left behind
        # otherwise) live in one folder, removed on exit; its path stays short, since Chromium's sockets
        # in it must fit a Unix socket path (108 bytes)
        self.profile = tempfile.mkdtemp(prefix="warpsplat-chromium-")
        self.port = free_port()
        self.proc = subprocess.Popen(
            [self.binary, *CHROMIUM_FLAGS, f"--user-data-dir={os.path.join(self.profile, 'p')}",
             f"--remote-debugging-port={self.port}", f"--window-size={self.width},{self.height}", "about:blank"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env={**os.environ, "TMPDIR": self.profile})
        self._ws_url = self._page_socket()
        return self

    def __exit__(self, *exc):
        self.proc.terminate()
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
        shutil.rmtree(self.profile, ignore_errors=True)

    def _page_socket(self, timeout: float = 30.0) -> str:
        deadline = time.time() + timeout
        while time.time() < deadline:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{self.port}/json/list", timeout=2) as r:
                    pages = [p for p in json.load(r) if p.get("type") == "page"]
                if pages:
                    return pages[0]["webSocketDebuggerUrl"]
            except OSError:
                pass
            if self.proc.poll() is not None:
                raise RuntimeError(f"chromium exited with code {self.proc.returncode}")
            time.sleep(0.2)
        raise TimeoutError("chromium did not open its DevTools port")

    def screenshot(self, url: str, until: Callable[[np.ndarray], bool], timeout: float = 120.0,
                   interval: float = 1.0) -> tuple[np.ndarray, bool]:
        """Open ``url`` and take screenshots every ``interval`` s until ``until(rgb [H, W, 3] uint8)`` holds
        or ``timeout`` passes; returns the last screenshot (taken again without the page's notices, if
        it had any) and whether ``until`` holds on it (or held on an earlier one)."""
        with self.page(url) as page:
            img, ok = page.screenshot_until(until, timeout, interval)
            if page.dismiss_notices():  # the picture without viser's notices over it
                img = page.capture()
                ok = ok or until(img)  # the page may have finished drawing meanwhile
            return img, ok

    def page(self, url: str) -> "Page":
        """A DevTools session on the browser's page, navigated to ``url`` (a context manager)."""
        return Page(self._ws_url, url, self.width, self.height)


class Page:
    """One DevTools websocket session: screenshots, JavaScript evaluation."""

    def __init__(self, ws_url: str, url: str, width: int, height: int):
        self.ws_url, self.url, self.width, self.height = ws_url, url, width, height
        self._next_id = 0

    def __enter__(self):
        from websockets.sync.client import connect

        self.ws = connect(self.ws_url, max_size=None, open_timeout=30)
        self.call("Emulation.setDeviceMetricsOverride", width=self.width, height=self.height, deviceScaleFactor=1,
                  mobile=False)
        self.call("Page.navigate", url=self.url)
        return self

    def __exit__(self, *exc):
        self.ws.close()

    def call(self, method: str, **params) -> dict:
        """One DevTools command; its result (events in between are dropped)."""
        self._next_id += 1
        i = self._next_id
        self.ws.send(json.dumps({"id": i, "method": method, "params": params}))
        while True:
            msg = json.loads(self.ws.recv(timeout=60))
            if msg.get("id") == i:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg.get("result", {})

    def evaluate(self, expression: str):
        """The value of a JavaScript expression in the page."""
        result = self.call("Runtime.evaluate", expression=expression, returnByValue=True)
        if "exceptionDetails" in result:
            raise RuntimeError(f"javascript failed: {result['exceptionDetails'].get('text')}")
        return result.get("result", {}).get("value")

    def capture(self) -> np.ndarray:
        """A screenshot of the page.  # -> [H, W, 3] uint8"""
        from PIL import Image

        data = self.call("Page.captureScreenshot", format="png")["data"]
        return np.asarray(Image.open(io.BytesIO(base64.b64decode(data))).convert("RGB"))

    def screenshot_until(self, until: Callable[[np.ndarray], bool], timeout: float = 120.0,
                         interval: float = 1.0) -> tuple[np.ndarray, bool]:
        """Screenshots every ``interval`` s until ``until`` holds on one or ``timeout`` passes."""
        deadline = time.time() + timeout
        while True:
            time.sleep(interval)
            img = self.capture()
            if until(img):
                return img, True
            if time.time() > deadline:
                return img, False

    def dismiss_notices(self, timeout: float = 10.0) -> int:
        """Close every notice on the page (their close buttons) and wait until they are gone; returns how
        many there were."""
        count = self.evaluate(f"(() => {{ const n = {NOTICES_JS}; n.forEach(e => {{ const b = e.querySelector("
                              "'button'); if (b) b.click(); }); return n.length; })()")
        deadline = time.time() + timeout
        while count and self.evaluate(f"{NOTICES_JS}.length") and time.time() < deadline:
            time.sleep(0.2)
        if count:
            time.sleep(NOTICE_FADE_SECONDS)
        return count

    def click_button(self, text: str) -> None:
        """Click the first button whose text contains ``text`` (``ValueError`` if there is none)."""
        found = self.evaluate("(() => { const b = [...document.querySelectorAll('button')]"
                              f".find(b => b.textContent.includes({json.dumps(text)})); if (b) b.click(); return !!b; }})()")
        if not found:
            raise ValueError(f"text: no button with {text!r} on the page")
