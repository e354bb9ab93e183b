"""The ``irs-casadi`` console script: declared in pyproject, dispatches to the modules'
``main(argv)`` with their options and exit statuses."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from irs_casadi import cli


def test_help_lists_every_subcommand(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["--help"]) == 0
    out = capsys.readouterr().out
    for name in ("solve", "verify", "train", "sweep"):
        assert f"  {name}" in out
    assert cli.main([]) == 2
    assert "subcommand is required" in capsys.readouterr().err
    assert cli.main(["solv"]) == 2
    assert "unknown subcommand 'solv'" in capsys.readouterr().err


def test_subcommand_help_is_the_modules_own(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["solve", "--help"]) == 0
    out = capsys.readouterr().out
    assert "--scheme" in out and "--sp2-power" in out
    assert cli.main(["verify", "--help"]) == 0
    assert "--realizations" in capsys.readouterr().out


def test_bad_input_keeps_the_modules_exit_status(capsys: pytest.CaptureFixture[str],
                                                 tmp_path: Path) -> None:
    assert cli.main(["solve", "--scheme", "nope", "--out", str(tmp_path)]) == 2
    assert "nope" in capsys.readouterr().err
    assert cli.main(["verify", str(tmp_path / "missing.json")]) == 2
    assert not any(tmp_path.iterdir())


def test_solve_then_verify_through_the_script(tmp_path: Path) -> None:
    """``python -m irs_casadi.cli`` (what the console script runs) from another folder."""
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "irs_casadi.cli", "solve", "--no-plot",
                           "--quiet", "--realizations", "100", "--out", str(out), "N=30"],
                          cwd=tmp_path, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads((out / "result.json").read_text())
    assert doc["certificate"]["ok"] is True and doc["scenario"]["N"] == 30
    proc = subprocess.run([sys.executable, "-m", "irs_casadi.cli", "verify",
                           str(out / "result.json"), "--realizations", "100"],
                          cwd=tmp_path, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert "certificate: OK" in proc.stdout


def test_train_without_torch_says_which_extra(monkeypatch: pytest.MonkeyPatch,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    import importlib

    real = importlib.import_module

    def no_torch(name: str, *a: object, **k: object) -> object:
        if name == "irs_casadi.train":
            raise ModuleNotFoundError("No module named 'torch'", name="torch")
        return real(name, *a, **k)

    monkeypatch.setattr(cli.importlib, "import_module", no_torch)
    assert cli.main(["train", "--help"]) == 2
    assert "irs-casadi[train]" in capsys.readouterr().err


def _closed_reader(cmd: list[str], cwd: Path) -> tuple[int, str]:
    """Run ``cmd`` with its standard output's reader gone before it prints."""
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=cwd)
    proc.stdout.close()
    err = proc.stderr.read().decode()
    return proc.wait(timeout=300), err


def test_a_closed_standard_output_ends_a_solve_without_a_traceback(tmp_path):
    """``python -m irs_casadi.solve ... | head``: the result is written, then the first
    print meets the closed pipe; exit 141 (as a tool stopped by SIGPIPE), no traceback."""
    rc, err = _closed_reader([sys.executable, "-m", "irs_casadi.solve", "--no-plot",
                              "--quiet", "--out", str(tmp_path / "r"), "N=40"], tmp_path)
    assert rc == 141, err
    assert "Traceback" not in err and "BrokenPipeError" not in err, err
    assert json.loads((tmp_path / "r" / "result.json").read_text())["objective"]["total_w"] > 0
    assert not (tmp_path / "r" / ".lock").exists()      # the output folder is released


def test_every_command_line_main_tolerates_a_closed_output(tmp_path):
    from irs_casadi import cli, frontier, regression, solve, sweep, train, verify
    from irs_casadi.common import ExitStatus

    assert ExitStatus.OUTPUT_CLOSED == 141
    for module in (cli, frontier, regression, solve, sweep, train, verify):
        assert module.main.__wrapped__ is not None, module.__name__
    code = ("import sys; from irs_casadi.common.closed_stdout import tolerates_closed_stdout;"
            " sys.exit(tolerates_closed_stdout(lambda: print('x', flush=True) or 0)())")
    rc, err = _closed_reader([sys.executable, "-c", code], tmp_path)
    assert rc == 141 and "Traceback" not in err, err


def test_a_broken_pipe_elsewhere_is_not_taken_for_a_closed_output():
    """A broken pipe to something else (e.g. a worker) while standard output is fine is
    a failure: re-raised, never exit 141."""
    from irs_casadi.common import closed_stdout

    def main():
        raise BrokenPipeError(32, "pipe to a worker")

    with pytest.raises(BrokenPipeError):
        closed_stdout.tolerates_closed_stdout(main)()


@pytest.mark.parametrize("module", ["irs_casadi.solve", "irs_casadi.frontier",
                                    "irs_casadi.sweep", "irs_casadi.verify",
                                    "irs_casadi.regression", "irs_casadi.train",
                                    "studies.rmin", "studies.rerun", "studies.report"])
def test_a_usage_error_is_one_line_and_exit_2(module, capsys):
    """An unknown flag: "<prog>: error: ..." on one line naming it, exit status 2,
    without argparse's usage block."""
    import importlib

    main = importlib.import_module(module).main
    try:
        rc = main(["--no-such-flag", "x"])
    except SystemExit as exc:   # argparse exits; train returns the status
        rc = exc.code
    assert rc == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and ": error: " in err[0] and "--no-such-flag" in err[0], err
