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


def test_casadis_interrupt_warning_is_dropped_and_other_lines_kept(capsys) -> None:
    """CasADi writes its warning in pieces (as measured: date, marker and location
    separately); the filter holds them to the newline and drops that line only."""
    import sys

    warning = ["CasADi - ", "2026", "-12-25 01:22:22", ' WARNING("',
               "KeyboardInterruptException", '") [', ".../ipopt_nlp.cpp:132", "]\n"]
    with native_output.stderr_without():
        sys.stderr.write("kept 1\nkept")
        sys.stderr.write(" 2\n")          # a line written in two pieces is kept whole
        for part in warning:
            sys.stderr.write(part)
        sys.stderr.write("partial")       # released when the block ends
    err = capsys.readouterr().err
    assert "KeyboardInterruptException" not in err
    assert err == "kept 1\nkept 2\npartial"


def test_a_signal_inside_ipopt_is_raised_without_casadis_warning(tmp_path) -> None:
    """A real SIGTERM sent while IPOPT iterates: the solve ends in KeyboardInterrupt
    (``interrupt.check``) and standard error holds none of CasADi's warning."""
    import subprocess
    import sys

    script = tmp_path / "interrupted_solve.py"
    script.write_text(
        "import os, signal, threading, casadi as ca\n"
        "from irs_casadi.common import interrupt\n"
        "from irs_casadi.optimizer import ipopt\n"
        "opti = ca.Opti(); x = opti.variable(200000)\n"
        "opti.minimize(ca.sumsqr(x - 1) + ca.sum1(ca.sin(x) ** 4))\n"
        "opti.subject_to(ca.vec(x[1:] - x[:-1]) <= 0.001)\n"
        "opti.solver('ipopt', {'print_time': False},\n"
        "            {'print_level': 0, 'sb': 'yes', 'max_iter': 3000, 'tol': 1e-14})\n"
        "started = threading.Event()\n"
        "opti.callback(lambda i: started.set())\n"
        "def stop():\n"
        "    started.wait()\n"
        "    os.kill(os.getpid(), signal.SIGTERM)\n"
        "threading.Thread(target=stop, daemon=True).start()\n"
        "try:\n"
        "    with interrupt.catching_sigint():\n"
        "        print('returned', ipopt.solve_opti(opti).status)\n"
        "except KeyboardInterrupt:\n"
        "    print('interrupted')\n")
    proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().splitlines()[-1] == "interrupted", proc.stdout
    assert "KeyboardInterruptException" not in proc.stderr, proc.stderr


def test_the_stderr_filter_leaves_other_threads_alone() -> None:
    """``sys.stderr`` is process-wide: a solve in another thread does not swap it (two
    overlapping swaps could leave a filter installed for good)."""
    import sys
    import threading

    seen = []

    def worker() -> None:
        with native_output.stderr_without():
            seen.append(sys.stderr)

    before = sys.stderr
    t = threading.Thread(target=worker)
    t.start()
    t.join()
    assert seen == [before] and sys.stderr is before
    with native_output.stderr_without():
        assert sys.stderr is not before      # the main thread's block is filtered
    assert sys.stderr is before
