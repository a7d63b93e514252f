"""benchmarks/loop_speed.py runs end to end on a tiny horizon: structure only, never timings
(the machine the tests run on is shared; its speed says nothing about the code)."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "benchmarks" / "loop_speed.py"

pytestmark = pytest.mark.skipif(not (ROOT / "scenarios" / "paper_sim_d2_c.toml").is_file(),
                                reason="the all-compiled scenario (issue 14) is not in this tree yet")


def test_loop_speed_runs_and_writes_its_json(tmp_path: Path) -> None:
    out = tmp_path / "loop_speed.json"
    done = subprocess.run([sys.executable, str(SCRIPT), "--stop-time", "0.05", "--repeats", "1",
                           "--profile-stop-time", "0.02", "--realtime-stop-time", "0.05", "--out", str(out)],
                          capture_output=True, text=True, timeout=900, cwd=str(ROOT), check=False)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    document = json.loads(out.read_text())
    for key in ("date", "machine", "versions", "load_at_start", "load_at_end", "rows", "targets", "profile",
                "realtime"):
        assert key in document, key
    assert document["versions"]["numpy"] and document["machine"]["cpus"]
    rows = document["rows"]
    assert rows["python_fmus_python_loop"]["ratio_to_baseline"] == pytest.approx(1.0)
    for key, row in rows.items():
        assert row["error"] is None, (key, row["error"])
        assert row["steps"] == round(0.05 / row["step"]) and row["real_time_factor"] > 0
        assert row["loop"] == row["loop_requested"], key
        assert all(isinstance(run["load_before"], list) for run in row["runs"])
    assert rows["compiled_native_loop"]["indexes"] == rows["compiled_python_loop"]["indexes"]  # same bits
    assert rows["python_fmus_native_loop"]["indexes"] == rows["python_fmus_python_loop"]["indexes"]
    profile = document["profile"]["compiled_native_loop"]["profile"]
    assert profile["steps"] == 200 and "loop (exchange, checks, recording)" in profile["per_step_ns"]
    realtime = document["realtime"]
    assert realtime["exit_code"] == 0 and realtime["loop"] == "native" and realtime["completed"]
    assert realtime["console_summary"].startswith("real time x1: ") and realtime["realtime"]["steps"] == 500
    assert {t["result"] for t in document["targets"]} <= {"PASS", "FAIL"}
