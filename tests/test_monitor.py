"""`fascdf run --monitor` (issue 24): the live view reads the loop's record while it steps
(a paced compiled run through the API; a rig emulator run in headless Chromium)."""
from __future__ import annotations

import json
import queue
import subprocess
import sys
import threading
import time
import urllib.request
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from browser_support import browser_or_skip
from compiled_support import make_tree

from fascdf.explore.monitor import recorded_rows

REPO = Path(__file__).resolve().parent.parent
STARTUP_TIMEOUT = 60.0


@pytest.fixture(scope="module")
def tree(fmu_dir: Path, compiled_dirs: dict[int, Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    """fmus/ with the Python blocks, RigInterface.fmu and the compiled blocks; scenarios/ pointing at them."""
    return make_tree(tmp_path_factory.mktemp("monitor_tree"), fmu_dir, compiled_dirs[2])


def test_recorded_rows_is_the_first_row_not_written() -> None:
    times = np.full(1001, np.nan)
    assert recorded_rows(times) == 0
    for rows in (1, 2, 500, 1000, 1001):
        times[:rows] = np.arange(rows) * 1e-3
        assert recorded_rows(times) == rows


@contextmanager
def monitored_run(*arguments: str) -> Iterator[tuple[subprocess.Popen, str]]:
    """`fascdf run ... --monitor --monitor-port 0` as a child; (the process, the monitor's URL)."""
    process = subprocess.Popen([sys.executable, "-m", "fascdf", "run", *arguments, "--monitor", "--monitor-port", "0",
                                "--quiet", "--no-figures"], cwd=REPO, stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True, start_new_session=True)
    lines: queue.Queue[str | None] = queue.Queue()

    def read() -> None:
        for line in process.stderr:
            lines.put(line)
        lines.put(None)

    threading.Thread(target=read, daemon=True).start()
    try:
        seen = []
        deadline = time.monotonic() + STARTUP_TIMEOUT
        while True:
            line = lines.get(timeout=max(0.1, deadline - time.monotonic()))
            assert line is not None, "the run ended without a monitor: " + "".join(seen)
            seen.append(line)
            if line.startswith("monitor: http://127.0.0.1:"):
                yield process, line.split("monitor: ", 1)[1].strip()
                break
    finally:
        if process.poll() is None:
            process.kill()
        process.wait(timeout=30)
        process.stdout.close()


def live(url: str) -> dict[str, Any]:
    with urllib.request.urlopen(url + "api/live", timeout=30) as response:
        return json.load(response)


def wait_for(condition: Any, timeout: float, what: str) -> Any:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(0.02)
    raise AssertionError(f"timed out waiting for {what}")


def test_the_monitor_follows_a_paced_run(tree: Path, tmp_path: Path) -> None:
    scenario = tree / "scenarios" / "paper_sim_d2_c.toml"
    with monitored_run(str(scenario), "--realtime", "1", "--stop-time", "1.5", "--out", str(tmp_path / "run")) as (
            process, url):
        first = wait_for(lambda: (d := live(url))["status"] == "running" and d["time"] > 0.2 and d, 30, "stepping")
        second = wait_for(lambda: (d := live(url))["time"] > first["time"] + 0.2 and d, 30, "the time to advance")
        assert second["steps_done"] > first["steps_done"] > 0 and second["status"] == "running"
        assert [f["file"] for f in second["figures"]][:2] == ["fig2_link_angle.png", "fig3_tracking_error.png"]
        assert all(curve.get("zoom") is None for f in second["figures"] for curve in f["curves"])
        assert process.wait(timeout=60) == 0
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert metrics["run"]["completed"] and metrics["run"]["realtime"]["steps"] == 15000


@pytest.fixture(scope="module")
def browser() -> Any:
    yield from browser_or_skip()


def test_the_monitor_page_shows_a_rig_run_advancing(browser: Any, tree: Path, rig_port: int, tmp_path: Path) -> None:
    """A paced 1 kHz lockstep run on the rig emulator, watched until the page has shown it
    advance, then stopped with SIGTERM (the page then shows it interrupted)."""
    from selenium.webdriver.common.by import By

    from fascdf.explore.browser import console_errors

    fmus = tree / "fmus"
    with monitored_run(str(tree / "scenarios" / "rig_lockstep.toml"), "--set", f"plant.port={rig_port}",
                       "--swap", f"observer={fmus / 'CdfObserverC.fmu'}", "--swap",
                       f"controller={fmus / 'FasControllerC.fmu'}", "--step", "1e-3", "--stop-time", "60",
                       "--realtime", "1", "--out", str(tmp_path / "rig")) as (process, url):
        browser.get(url)

        def shown() -> tuple[str, float]:
            status = browser.find_element(By.TAG_NAME, "body").get_attribute("data-status")
            return status, float(browser.find_element(By.ID, "time").get_attribute("data-time"))

        status, first = wait_for(lambda: (s := shown())[1] > 0.1 and s, 60, "the page to show the rig run")
        assert status == "running"
        status, later = wait_for(lambda: (s := shown())[1] > first + 0.2 and s, 60, "the page's time to advance")
        assert status == "running" and later < 60
        assert browser.find_element(By.ID, "scenario").text == "rig_lockstep"
        assert len(browser.find_elements(By.CSS_SELECTOR, ".figure canvas")) >= 6
        process.terminate()
        assert process.wait(timeout=60) == 143
    assert wait_for(lambda: shown()[0] == "interrupted", 30, "the page to show the run's end")
    assert console_errors(browser) == []
    metrics = json.loads((tmp_path / "rig.incomplete" / "metrics.json").read_text())
    assert metrics["run"]["status"] == "interrupted" and metrics["run"]["steps_done"] >= later * 1000


def shown_window(browser: Any) -> dict[str, list[tuple[list[float], list[float]]]]:
    """Each figure's curves as the page shows them: (x, y) of every trace."""
    return browser.execute_script(
        "const out = {}; for (const element of document.querySelectorAll('.figure')) "
        "out[element.dataset.figure] = element.data.map((trace) => [Array.from(trace.x), Array.from(trace.y)]); "
        "return out;")


def expected_window(times: np.ndarray, values: np.ndarray, size: int, points: int) -> tuple[np.ndarray, np.ndarray]:
    """The rolling window computed here, bin by bin: each whole bin of `size` rows (counted
    from row 0) as its smallest and largest sample in time order, the rows after the last
    whole bin as they are; the last `points` points of that."""
    index: list[int] = []
    whole = len(values) // size * size
    for start in range(0, whole if size > 1 else 0, size):
        block = values[start:start + size]
        index += sorted((start + int(np.argmin(block)), start + int(np.argmax(block))))
    index += range(whole if size > 1 else 0, len(values))
    kept = np.array(index[-points:])
    return times[kept].astype(np.float32), values[kept].astype(np.float32)


def test_the_monitor_page_keeps_the_last_window_of_the_recorded_signals(browser: Any, tree: Path,
                                                                         tmp_path: Path) -> None:
    """A paced run watched from its start to its end with a 0.5 s window: the page, which
    appended the rows of every reply, shows at the end exactly the envelope of the last
    0.5 s of the signals the run wrote (float32, as sent)."""
    from fascdf.explore.browser import console_errors
    from fascdf.sim.figures import curve_values
    from fascdf.sim.results import read_run

    scenario = tree / "scenarios" / "paper_sim_d2_c.toml"
    with monitored_run(str(scenario), "--realtime", "1", "--stop-time", "4", "--monitor-window", "0.5",
                       "--format", "mat", "--out", str(tmp_path / "run")) as (process, url):
        browser.get(url)
        wait_for(lambda: browser.execute_script("return Number(document.body.dataset.replies || 0) > 0"), 30,
                 "the page's first reply")
        assert process.wait(timeout=60) == 0
        wait_for(lambda: browser.execute_script("return document.body.dataset.state === 'idle'"), 30,
                 "the page to show the run's end")
        shown = shown_window(browser)
        replies = int(browser.execute_script("return document.body.dataset.replies"))
    assert browser.execute_script("return document.body.dataset.status") == "completed"
    assert console_errors(browser) == []
    assert replies > 5   # the window was built from many replies, not one
    metrics, run = read_run(tmp_path / "run")
    size, points = 20, 500   # 0.5 s of 1e-4 s rows in bins for about 500 points (fascdf.explore.monitor)
    assert len(run.times) == 40001
    for spec in metrics["run"]["figures"]:
        for j, curve in enumerate(spec["curves"]):
            x, y = expected_window(run.times, curve_values(curve["expression"], run), size, points)
            assert x[-1] == np.float32(4.0) and x[0] < np.float32(3.5 + 2 * size * 1e-4)
            np.testing.assert_array_equal(np.array(shown[spec["file"]][j][0], dtype=np.float32), x)
            np.testing.assert_array_equal(np.array(shown[spec["file"]][j][1], dtype=np.float32), y)


def test_the_replies_since_the_last_one_add_up_to_the_rolling_window() -> None:
    """Without a browser: a page's replies (api/live/NEXT) appended and cut to window_points,
    asked at uneven times while a record fills, end with the window computed bin by bin."""
    import base64
    import types

    from fascdf.explore.monitor import Monitor

    def floats(text: str) -> np.ndarray:
        return np.frombuffer(base64.b64decode(text), dtype="<f4")

    specs = [{"file": "a.png", "title": "a", "ylabel": "a",
              "curves": [{"expression": "p.x"}, {"expression": "p.x * 2"}]}]
    scenario = types.SimpleNamespace(name="synthetic", figure_specs=specs, record_interval=1)
    system = types.SimpleNamespace(scenario=scenario, recorded=["p.x"], start_time=0.0, stop_time=3.0, steps=3000)
    monitor = Monitor(system, window=1.0)   # type: ignore[arg-type]
    assert (monitor.bin_rows, monitor.window_points) == (4, 500)
    times, samples = np.full(3001, np.nan), np.full((3001, 1), np.nan)
    values = np.sin(np.arange(3001) * 0.37) * np.arange(3001)
    monitor.attach(times, samples)
    shown: list[list[np.ndarray]] = [[np.empty(0, np.float32)] * 2 for _ in range(2)]
    since, resets = 0, 0
    for rows in [*range(1, 3001, 97), 3001]:
        times[:rows], samples[:rows, 0] = np.arange(rows) * 1e-3, values[:rows]
        if rows == 3001:
            monitor.finish("completed", None, None)
        document = monitor.live(since)
        since, resets = document["next"], resets + document["reset"]
        for j, curve in enumerate(document["figures"][0]["curves"] if document["figures"] else []):
            for k, axis in enumerate("xy"):
                added = floats(curve["full"][axis])
                shown[j][k] = added if document["reset"] else np.concatenate([shown[j][k], added])
                shown[j][k] = shown[j][k][-document["window_points"]:]
    assert resets == 1
    for j, factor in enumerate((1, 2)):
        x, y = expected_window(times, values * factor, 4, 500)
        np.testing.assert_array_equal(shown[j][0], x)
        np.testing.assert_array_equal(shown[j][1], y)
