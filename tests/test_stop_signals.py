"""Ctrl-C and SIGTERM stop a compiled-loop run at once, mid-chunk, with the partial results kept.

Python's signal handler only runs between calls into C, so the compiled loop (c/master_loop)
holds a C handler for SIGINT and SIGTERM while it runs: it sets the stop flag the loop reads
before every step and passes the signal on to Python's handler. Before, a real-time run at
100 Hz ran out its chunk of 2000 steps (up to 20 s) first. The child gets its own session,
so SIGINT is not ignored in it (a non-interactive shell starts background jobs with SIGINT
ignored). The latency is printed, not asserted beyond a generous bound: the machine is shared.
"""
from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

#: Far beyond the 0.2 s the loop needs (it stops before its next step), far below the 20 s of
#: a whole chunk at 100 Hz: Python's start-up and writing the results on a loaded machine.
GENEROUS = 8.0


@pytest.mark.parametrize(("sent", "exit_code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_ends_a_real_time_compiled_loop_run_mid_chunk(compiled_trees: dict[int, Path], tmp_path: Path,
                                                               sent: int, exit_code: int) -> None:
    scenario = compiled_trees[2] / "scenarios" / "paper_sim_d2_c.toml"
    out = tmp_path / "run"
    child = subprocess.Popen([sys.executable, "-m", "fascdf", "run", str(scenario), "--step", "0.01", "--stop-time",
                              "60", "--realtime", "1", "--out", str(out), "--no-figures"],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        started = child.stdout.readline()   # printed (flushed) just before the loop starts
        assert "(native loop)" in started, started + child.stderr.read()
        time.sleep(1.0)                      # well inside the first chunk of 2000 steps (20 s)
        signalled = time.monotonic()
        child.send_signal(sent)
        code = child.wait(timeout=60)
        latency = time.monotonic() - signalled
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    stderr = child.stderr.read()
    print(f"{signal.Signals(sent).name}: exit {code} {latency:.3f} s after the signal")
    assert code == exit_code, stderr
    assert latency < GENEROUS, (latency, stderr)
    run = json.loads((tmp_path / "run.incomplete" / "metrics.json").read_text())["run"]
    assert run["completed"] is False and run["status"] == "interrupted"
    # stopped within the first chunk, about 1 s (100 steps) after the loop started: not at its end
    assert 0 < run["steps_done"] < 2000, run
    rows = (tmp_path / "run.incomplete" / "signals.csv").read_text().splitlines()
    assert len(rows) >= run["steps_done"], len(rows)


@pytest.mark.parametrize("realtime", [None, 1.0])
def test_the_loop_itself_stops_before_its_next_step(compiled_trees: dict[int, Path], realtime: float | None) -> None:
    """In process, from a timer thread (the signal may land on either thread: the C handler
    only sets the flag): the time from the signal to run_system's return, with and without
    real-time pacing."""
    import os
    import threading

    from fascdf.sim.master import run_system
    from fascdf.sim.scenario import load_scenario
    from fascdf.sim.system import assemble

    # Without pacing the compiled loop runs the paper's 30 s in about 0.26 s, so that run would end
    # before the timer fires: 300 s (about 3 s here) outlasts it on a machine twice as fast.
    system = assemble(load_scenario(compiled_trees[2] / "scenarios" / "paper_sim_d2_c.toml"), {},
                      60.0 if realtime else 300.0, 0.01 if realtime else None, None)
    signalled: list[float] = []
    initialised = threading.Event()

    def interrupt() -> None:
        # from the FMUs' initialisation on (setting up a 300 s run's recording takes a while on a
        # loaded machine, and a signal before the loop holds its handler is Python's KeyboardInterrupt)
        initialised.wait(timeout=60)
        time.sleep(0.5)
        signalled.append(time.monotonic())
        os.kill(os.getpid(), signal.SIGINT)

    timer = threading.Thread(target=interrupt, daemon=True)
    timer.start()
    result = run_system(system, realtime=realtime, on_initialised=initialised.set)
    latency = time.monotonic() - signalled[0]
    timer.join()
    print(f"realtime {realtime}: stopped {latency:.3f} s after SIGINT, {result.steps_done} steps done")
    assert result.loop == "native" and not result.completed and result.status == "interrupted", result.error
    assert 0 < result.steps_done < system.steps and latency < GENEROUS
