"""The worked example ``examples/quickstart.py`` runs end to end (so it cannot rot) and
writes what it says: a certified result, the figures as PNG and PDF. About 10 s of CPU
(N = 60)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def test_quickstart_runs(tmp_path: Path) -> None:
    out = tmp_path / "out"
    env = {**os.environ, "IRS_CASADI_EXAMPLE_OUT": str(out), "OMP_NUM_THREADS": "1",
           "MPLBACKEND": "Agg"}
    proc = subprocess.run([sys.executable, str(REPO / "examples" / "quickstart.py")],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "certificate         : OK" in proc.stdout
    assert proc.stdout.count("certified True") == 3
    doc = json.loads((out / "ps" / "result.json").read_text())
    assert doc["certificate"]["ok"] is True and doc["scenario"]["N"] == 60
    for stem in ("ps_vs_oma", "comm_power_vs_rmin"):
        assert (out / f"{stem}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert (out / f"{stem}.pdf").read_bytes()[:5] == b"%PDF-"
    assert (out / "trajectory_ps.pdf").read_bytes()[:5] == b"%PDF-"
