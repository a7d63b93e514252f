"""Headless Firefox (Debian's firefox-esr) for the explorer's page, driven over Marionette.

Debian has no geckodriver (Selenium's bridge to Firefox), and Selenium would download one,
so the tests speak Firefox's own remote protocol, Marionette, directly: each message is
`LENGTH:JSON`, a command `[0, id, name, parameters]`, a reply `[1, id, error, result]`
(the WebDriver commands under their Marionette names). The profile turns off everything
that would reach the network (remote settings point at the discard port of 127.0.0.1) and
sends the page's console messages and uncaught errors to Firefox's stdout, which the tests
read: `console.error: "..."` (a page's console call) and `JavaScript error: URL, line N: ...`.
"""
from __future__ import annotations

import json
import shutil
import socket
import subprocess
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

FIREFOX = ("firefox-esr", "firefox")
PREFERENCES = {
    "marionette.port": 0,                          # any free port, written to MarionetteActivePort
    "devtools.console.stdout.content": True,       # the page's console and errors on stdout
    "devtools.console.stdout.chrome": False,
    "services.settings.server": "http://127.0.0.1:9/",
    "app.normandy.enabled": False, "app.update.enabled": False, "app.shield.optoutstudies.enabled": False,
    "datareporting.healthreport.uploadEnabled": False, "datareporting.policy.dataSubmissionEnabled": False,
    "toolkit.telemetry.enabled": False, "network.connectivity-service.enabled": False,
    "network.captive-portal-service.enabled": False, "network.dns.disablePrefetch": True,
    "browser.safebrowsing.malware.enabled": False, "browser.safebrowsing.phishing.enabled": False,
    "browser.safebrowsing.downloads.enabled": False, "extensions.update.enabled": False,
    "extensions.blocklist.enabled": False, "extensions.getAddons.cache.enabled": False,
    "browser.search.update": False, "browser.region.network.url": "", "geo.provider.network.url": "",
    "browser.startup.homepage": "about:blank", "browser.newtabpage.enabled": False,
    "browser.topsites.contile.enabled": False, "browser.discovery.enabled": False,
}
TIMEOUT = 60.0


class Firefox:
    """One headless Firefox with a fresh profile and a Marionette session."""

    def __init__(self, binary: str) -> None:
        self.profile = Path(tempfile.mkdtemp(prefix="fascdf_firefox_"))
        (self.profile / "user.js").write_text("".join(f"user_pref({json.dumps(k)}, {json.dumps(v)});\n"
                                                      for k, v in PREFERENCES.items()))
        self.log = self.profile / "stdout.txt"
        with self.log.open("w") as out:
            self.process = subprocess.Popen([binary, "--headless", "--marionette", "--no-remote", "--profile",
                                             str(self.profile)], stdout=out, stderr=subprocess.STDOUT)
        port_file = self.profile / "MarionetteActivePort"
        deadline = time.monotonic() + TIMEOUT
        while not (port_file.exists() and port_file.read_text().strip()):
            if time.monotonic() > deadline or self.process.poll() is not None:
                self.quit()
                raise RuntimeError(f"Firefox did not open Marionette: {self.log.read_text()[-2000:]}")
            time.sleep(0.05)
        self.socket = socket.create_connection(("127.0.0.1", int(port_file.read_text())), timeout=TIMEOUT)
        self.serial = 0
        hello = self._receive()
        assert hello.get("marionetteProtocol") == 3, hello
        self.capabilities = self.command("WebDriver:NewSession", {"capabilities": {}})["capabilities"]

    def _receive(self) -> Any:
        head = b""
        while not head.endswith(b":"):
            head += self.socket.recv(1)
        length, body = int(head[:-1]), b""
        while len(body) < length:
            body += self.socket.recv(length - len(body))
        return json.loads(body)

    def command(self, name: str, parameters: dict[str, Any] | None = None) -> Any:
        self.serial += 1
        message = json.dumps([0, self.serial, name, parameters or {}]).encode()
        self.socket.sendall(str(len(message)).encode() + b":" + message)
        kind, serial, error, result = self._receive()
        assert kind == 1 and serial == self.serial, (kind, serial)
        if error:
            raise RuntimeError(f"{name}: {error.get('error')}: {error.get('message')}")
        return result

    def get(self, url: str) -> None:
        self.command("WebDriver:Navigate", {"url": url})

    def script(self, source: str, *args: Any) -> Any:
        return self.command("WebDriver:ExecuteScript", {"script": source, "args": list(args)})["value"]

    def type_into(self, name: str, text: str) -> None:
        """Select the control's text and type `text`, as a user does (WebDriver key events)."""
        element = self.command("WebDriver:FindElement", {"using": "css selector", "value": f'[name="{name}"]'})
        handle = next(iter(element["value"].values())) if "value" in element else next(iter(element.values()))
        reference = {"element-6066-11e4-a52e-4f735466cecf": handle}
        self.command("WebDriver:ElementClear", {"id": handle, **reference})
        self.command("WebDriver:ElementSendKeys", {"id": handle, "text": text, **reference})

    def wait_idle(self, run_other_than: str | None = None) -> None:
        deadline = time.monotonic() + TIMEOUT
        while True:
            state, run = self.script("return [document.body.dataset.state || null, document.body.dataset.run || null]")
            if state == "idle" and (run_other_than is None or run != run_other_than):
                return
            if time.monotonic() > deadline:
                raise TimeoutError(f"the page stayed {state} (run {run})")
            time.sleep(0.05)

    def page_errors(self) -> list[str]:
        """The page's console errors and uncaught exceptions so far (Firefox's own modules log
        their messages unquoted, with a prefix; a page's console call is quoted)."""
        return [line for line in self.log.read_text(errors="replace").splitlines()
                if line.startswith(('console.error: "', "JavaScript error: http"))]

    def quit(self) -> None:
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait(timeout=30)
        shutil.rmtree(self.profile, ignore_errors=True)


def firefox_or_skip() -> Iterator[Firefox]:
    binary = next((path for name in FIREFOX if (path := shutil.which(name))), None)
    if binary is None:
        pytest.skip("the Debian package firefox-esr is not installed "
                    "(apt-get install firefox-esr; .ci/run installs it)")
    browser = Firefox(binary)
    try:
        yield browser
    finally:
        browser.quit()
