"""Unit conversions: known values and round trips."""

from __future__ import annotations

import numpy as np

from irs_casadi.common import units


def test_known_values():
    # atol=0 everywhere: the default atol=1e-8 of np.isclose would accept 0 for 1e-19
    def close(got, want, rtol=1e-14):
        np.testing.assert_allclose(got, want, rtol=rtol, atol=0)

    close(units.db_to_lin(-50.0), 1e-5)
    close(units.db_to_lin(-100.0), 1e-10)
    close(units.db_to_lin(2.0), 1.5848931924611136)
    close(units.dbm_to_w(36.0), 3.981071705534973)
    close(units.dbm_to_w(-160.0), 1e-19)                # Table II noise density, 1 Hz
    close(units.dbm_to_w(30.0), 1.0, rtol=1e-15)
    close(units.dbw_to_w(-50.0), 1e-5)
    close(units.dbw_to_w(-130.0), 1e-13)
    close(units.lin_to_db(100.0), 20.0, rtol=1e-15)
    close(units.lin_to_db(1e-19), -190.0)
    close(units.w_to_dbm(1e-19), -160.0)
    np.testing.assert_allclose(units.w_to_dbm(1e-3), 0.0, rtol=0, atol=1e-12)
    # vectorized over tiny values: each element, not just the largest one
    close(units.dbm_to_w(np.array([-160.0, -170.0, -200.0])), [1e-19, 1e-20, 1e-23])


def test_round_trips_vectorized():
    x_db = np.linspace(-200.0, 60.0, 27).reshape(3, 9)
    back = units.lin_to_db(units.db_to_lin(x_db))
    assert back.shape == (3, 9)
    np.testing.assert_allclose(back, x_db, rtol=0, atol=1e-10)
    np.testing.assert_allclose(units.w_to_dbm(units.dbm_to_w(x_db)), x_db, rtol=0, atol=1e-10)
    # dBm and dBW differ by exactly 30 dB
    np.testing.assert_allclose(units.dbm_to_w(x_db + 30.0), units.dbw_to_w(x_db), rtol=1e-12)
