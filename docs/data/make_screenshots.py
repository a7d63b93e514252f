"""The screenshots of docs/explore.md, taken in headless Chromium (fascdf.explore.browser):

- docs/figures/explore.png: `fascdf explore paper_sim_d2_c`, alpha = 2 pinned, alpha = 3 shown;
- docs/figures/monitor.png: `fascdf run rig_lockstep --compiled --realtime 1 --monitor` against
  the rig emulator (`fascdf rig-emulator`), some seconds into the run.

    fascdf build                          # the FMUs, the compiled blocks included
    python docs/data/make_screenshots.py
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "benchmarks"))

from explore_speed import child, read_url, wait  # noqa: E402

from fascdf.explore.browser import start_browser  # noqa: E402

FIGURES = ROOT / "docs" / "figures"


def explorer_shot(driver: object, target: Path) -> None:
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys

    process = child(["explore", "paper_sim_d2_c", "--port", "0", "--out", tempfile.mkdtemp(prefix="shots_")])
    try:
        driver.get(read_url(process.stdout))
        wait(driver, "return document.body.dataset.state === 'idle' && document.body.dataset.run")
        driver.find_element(By.ID, "pin").click()
        field = driver.find_element(By.NAME, "observer.alpha")
        field.send_keys(Keys.CONTROL, "a")
        field.send_keys("3")
        wait(driver, "return document.body.dataset.state === 'idle' && document.body.dataset.run === '2'")
        time.sleep(0.5)
        driver.save_screenshot(str(target))
    finally:
        process.terminate()
        process.wait(timeout=30)


def monitor_shot(driver: object, target: Path, seconds: float) -> None:
    emulator = subprocess.Popen([sys.executable, "-m", "fascdf.tools.rig_emulator", "--port", "0"], cwd=ROOT,
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        port = int(emulator.stdout.readline().split("listening on 127.0.0.1:")[1].split()[0])
        run = child(["run", "rig_lockstep", "--compiled", "--set", f"plant.port={port}", "--realtime", "1",
                     "--stop-time", str(seconds + 5), "--quiet", "--no-figures", "--monitor", "--monitor-port", "0",
                     "--out", str(Path(tempfile.mkdtemp(prefix="shots_")) / "rig")])
        try:
            driver.get(read_url(run.stderr))
            wait(driver, f"return Number(document.getElementById('time').dataset.time) > {seconds}", seconds + 120)
            driver.save_screenshot(str(target))
        finally:
            run.kill()
            run.wait(timeout=30)
    finally:
        emulator.kill()
        emulator.wait(timeout=30)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=12.0, help="into the rig run when the monitor is shot")
    args = parser.parse_args(argv)
    driver = start_browser(1400, 1050)
    try:
        explorer_shot(driver, FIGURES / "explore.png")
        driver.set_window_size(1400, 1150)
        monitor_shot(driver, FIGURES / "monitor.png", args.seconds)
    finally:
        driver.quit()
    print(f"wrote {FIGURES / 'explore.png'} and {FIGURES / 'monitor.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
