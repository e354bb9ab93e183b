"""Shared fixtures: scenarios and UAV positions spread over the box (physics tests), a
private user models folder (every test), the runs a sweep executes (sweep tests)."""

from __future__ import annotations

import numpy as np
import pytest

from irs_casadi.system.scenario import Scenario
from irs_casadi.workflows import sweeps


@pytest.fixture(autouse=True, scope="session")
def _private_user_models(tmp_path_factory: pytest.TempPathFactory):
    """The user models folder (``surrogate.user_models_dir``) is an empty temporary folder:
    no test reads or writes the real one in the home folder (subprocesses inherit it)."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("IRS_CASADI_USER_MODELS", str(tmp_path_factory.mktemp("user-models")))
        yield


@pytest.fixture
def paper_scenario() -> Scenario:
    """Table II defaults (K = 3, T = 50 s, N = 500, M = 10 x 10)."""
    return Scenario()


@pytest.fixture
def strong_irs_scenario() -> Scenario:
    """A variant where the reflected link matters (alpha_RG = 2; PAPER-NOTES 15).

    Under Table II the reflected power is ~30 dB below the direct one, so tests that
    must tell M from M^2 (or a right phase convention from a wrong one) use this.
    """
    return Scenario(alpha_rg=2.0)


@pytest.fixture
def box_positions_m() -> np.ndarray:
    """Six UAV positions spread over the flight box (corners, centre, near the IRS), (6, 3) m."""
    return np.array([
        [0.0, 400.0, 100.0],     # right above the IRS's column, lowest altitude
        [50.0, 350.0, 120.0],
        [250.0, 250.0, 150.0],
        [500.0, 0.0, 300.0],
        [0.0, 0.0, 100.0],
        [100.0, 450.0, 200.0],   # right above user 2
    ])



@pytest.fixture
def executions(monkeypatch) -> list[str]:
    """Keys of the sweep runs actually executed (not read from the cache), in order."""
    calls: list[str] = []
    real = sweeps._execute

    def counting(spec, opts, run_dir, record):
        calls.append(record.key)
        return real(spec, opts, run_dir, record)

    monkeypatch.setattr(sweeps, "_execute", counting)
    return calls
