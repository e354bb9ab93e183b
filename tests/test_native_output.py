"""HiGHS's stray debug line is filtered from standard output; nothing else is lost."""

from __future__ import annotations

import os

import numpy as np
import pytest

from irs_casadi.common import native_output
from irs_casadi.optimizer.scheduling import timesharing
from irs_casadi.optimizer.scheduling.timesharing import rounding
from irs_casadi.system.scenario import Scenario

STRAY = native_output.HIGHS_STRAY_LINES[0]


def _native_print(text: str) -> None:
    """Write to descriptor 1 the way C++ code does (below Python's sys.stdout)."""
    os.write(1, text.encode())


def test_the_stray_line_is_dropped_and_every_other_line_kept(capfd) -> None:
    print("before", flush=True)
    with native_output.filtered_stdout():
        _native_print(f"native 1\n{STRAY}\n")
        print("python inside", flush=True)
        _native_print(f"  {STRAY}  \nnative 2\n")
    print("after", flush=True)
    lines = capfd.readouterr().out.splitlines()
    assert STRAY not in "\n".join(lines)
    # (pytest captures Python's prints apart from descriptor 1: order within each only)
    assert [x for x in lines if x.startswith("native")] == ["native 1", "native 2"]
    assert [x for x in lines if not x.startswith("native")] == ["before", "python inside",
                                                                  "after"]


def test_output_is_written_back_when_the_block_raises(capfd) -> None:
    with pytest.raises(KeyboardInterrupt), native_output.filtered_stdout():
        _native_print(f"kept\n{STRAY}\n")
        raise KeyboardInterrupt
    _native_print("restored\n")
    assert capfd.readouterr().out.splitlines() == ["kept", "restored"]


def test_the_rounding_milp_runs_inside_the_filter(monkeypatch, capfd) -> None:
    """The rounding MILP of subproblem 1 (the one HiGHS prints from): a stand-in for
    scipy's milp prints the stray line natively; none of it reaches standard output."""
    real = rounding.optimize.milp
    calls = []

    def milp(*args, **kwargs):
        calls.append(1)
        _native_print(f"{STRAY}\n")
        return real(*args, **kwargs)

    monkeypatch.setattr(rounding.optimize, "milp", milp)
    scen = Scenario(users_m=((300.0, 150.0, 0.0), (50.0, 400.0, 0.0)), N=6, T_s=6.0,
                    rmin_bps_hz=(2.0, 3.0))
    rng = np.random.default_rng(3)
    base = 1e3 * scen.noise_w / scen.p_peak_w * rng.uniform(0.2, 1.0, (scen.N, scen.K))
    g = {"sic": base, "oma": base, "nsic": base * rng.uniform(0.3, 1.0, base.shape)}
    rd = timesharing.round_binary(scen, timesharing.relax(scen, g, allow_noma=False))
    assert calls, "the rounding did not reach its MILP"
    assert rd.schedule.shape == (scen.N, 2)
    assert STRAY not in capfd.readouterr().out
