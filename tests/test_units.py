"""Unit conversions: known values and round trips."""

from __future__ import annotations

import numpy as np

from irs_casadi import units


def test_known_values():
    assert np.isclose(units.db_to_lin(-50.0), 1e-5, rtol=1e-14)
    assert np.isclose(units.db_to_lin(2.0), 1.5848931924611136, rtol=1e-14)
    assert np.isclose(units.dbm_to_w(36.0), 3.981071705534973, rtol=1e-14)
    assert np.isclose(units.dbm_to_w(-160.0), 1e-19, rtol=1e-14)
    assert np.isclose(units.dbm_to_w(30.0), 1.0, rtol=1e-15)
    assert np.isclose(units.dbw_to_w(-50.0), 1e-5, rtol=1e-14)
    assert np.isclose(units.lin_to_db(100.0), 20.0, rtol=1e-15)
    assert np.isclose(units.w_to_dbm(1e-3), 0.0, atol=1e-12)


def test_round_trips_vectorized():
    x_db = np.linspace(-200.0, 60.0, 27).reshape(3, 9)
    back = units.lin_to_db(units.db_to_lin(x_db))
    assert back.shape == (3, 9)
    np.testing.assert_allclose(back, x_db, rtol=0, atol=1e-10)
    np.testing.assert_allclose(units.w_to_dbm(units.dbm_to_w(x_db)), x_db, rtol=0, atol=1e-10)
    # dBm and dBW differ by exactly 30 dB
    np.testing.assert_allclose(units.dbm_to_w(x_db + 30.0), units.dbw_to_w(x_db), rtol=1e-12)
