"""Ctrl-C during a CLI solve still writes the best layout, with its proven bound, as `interrupted`."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.slow
@pytest.mark.parametrize("solver", ["branch-and-cut", "highs"])
def test_ctrl_c_writes_best_layout_with_bound(tmp_path, solver):
    out = tmp_path / "layout.json"
    proc = subprocess.Popen(
        [sys.executable, "-m", "markeropt", "solve", str(ROOT / "models" / "room1.toml"), "-M", "12", "--solver", solver,
         "--json", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path, env={**os.environ, "PYTHONUNBUFFERED": "1"},
        # a test run started in the background (nohup, `&`) ignores SIGINT, and so would the child: a
        # user's Ctrl-C reaches a foreground process, so give the child the default disposition
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    # wait until the solver is running (its first progress line), then interrupt it
    t0 = time.time()
    seen = ""
    while time.time() - t0 < 60:
        line = proc.stderr.readline()
        seen += line
        if "incumbent" in line:
            break
    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, seen + stderr
    data = json.loads(out.read_text())
    assert data["status"] == "interrupted"
    assert len(data["markers"]) == 12
    assert data["bound"] is not None and 1.0 >= data["bound"] >= data["coverage"] > 0.8
    assert "interrupted" in stdout
