"""What an import and a solve load: ``import irs_casadi`` and a Scenario stay light (no
Matplotlib, scipy.stats, torch or CasADi); a ``--no-plot`` solve (and its certificate)
never loads Matplotlib, scipy.stats, scipy.signal or torch. Each probe runs in a fresh
interpreter, since the test process itself has imported everything."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _loaded(code: str, watch: tuple[str, ...]) -> dict:
    """Run ``code`` in a fresh interpreter; the modules of ``watch`` it loaded and the
    value it left in ``rc``."""
    probe = textwrap.dedent(code) + textwrap.dedent(f"""
        import json, sys
        print(json.dumps({{"loaded": sorted(m for m in {watch!r} if m in sys.modules),
                          "rc": globals().get("rc")}}))
        """)
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.run([sys.executable, "-c", probe], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_import_and_a_no_plot_solve_load_only_what_they_use(tmp_path):
    """``import irs_casadi`` + a Scenario: no Matplotlib, scipy.stats, torch, CasADi (held
    before the lazy ncx2/binomial functions too); a --no-plot solve of N = 20 and its
    certificate: no Matplotlib, scipy.stats, scipy.signal or torch."""
    light = _loaded("""
        import irs_casadi
        from irs_casadi import Scenario
        Scenario(N=20)
        """, ("matplotlib", "scipy.stats", "torch", "casadi"))
    assert light["loaded"] == []
    solved = _loaded(f"""
        from irs_casadi import solve
        rc = int(solve.main(["--no-plot", "--quiet", "--max-iter", "2",
                             "--out", {str(tmp_path / "out")!r}, "N=20"]))
        """, ("matplotlib", "scipy.stats", "scipy.signal", "torch"))
    assert solved["rc"] == 0
    assert solved["loaded"] == []
    assert (tmp_path / "out" / "result.json").is_file()
