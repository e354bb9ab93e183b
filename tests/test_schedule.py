"""The Schedule value type: validation, masks, served entries, option index."""

from __future__ import annotations

import numpy as np
import pytest

from irs_casadi.system.schedule import ROLE_NAMES, Schedule, ServedEntries

SCH = np.array([[0, 0], [1, 2], [-1, -1], [2, 1]])


def test_masks_and_views():
    s = Schedule.from_array(SCH, 3)
    assert (s.N, s.K) == (4, 3)
    assert s.pairs.dtype == np.int64 and not s.pairs.flags.writeable
    np.testing.assert_array_equal(s.first, [0, 1, -1, 2])
    np.testing.assert_array_equal(s.second, [0, 2, -1, 1])
    np.testing.assert_array_equal(s.idle_mask, [False, False, True, False])
    np.testing.assert_array_equal(s.oma_mask, [True, False, False, False])
    np.testing.assert_array_equal(s.noma_mask, [False, True, False, True])
    assert s.has_noma and not Schedule.from_array([[1, 1], [-1, -1]], 3).has_noma
    np.testing.assert_array_equal(s.served_mask(), [[1, 0, 0], [0, 1, 1], [0, 0, 0], [0, 1, 1]])
    np.testing.assert_array_equal(s.slots_per_user(), [1, 2, 2])
    assert s == Schedule.from_array(SCH.astype(float), 3) and hash(s) == hash(
        Schedule.from_array(SCH, 3))
    assert s != Schedule.from_array(SCH, 4)


def test_served_entries_roles_and_order():
    e = Schedule.from_array(SCH, 3).served_entries()
    assert isinstance(e, ServedEntries)
    # OMA slots, then the SIC users of NOMA slots, then their non-SIC users
    assert e.slot.tolist() == [0, 1, 3, 1, 3]
    assert e.user.tolist() == [0, 1, 2, 2, 1]
    assert e.partner.tolist() == [0, 2, 1, 1, 2]
    assert [ROLE_NAMES[r] for r in e.role] == ["oma", "sic", "sic", "nsic", "nsic"]


@pytest.mark.parametrize("bad, count", [([[0, -1]], 2), ([[3, 3]], 2), ([[0.5, 0]], 1),
                                        ([[-2, -2]], 2), ([[np.nan, 1]], 1), ([[1, 1]], 0)])
def test_violations_count_and_from_array_rejects(bad, count):
    assert Schedule.violations(np.array(bad, dtype=float), 3) == count
    if count:
        with pytest.raises(ValueError, match=r"^schedule"):
            Schedule.from_array(np.array(bad, dtype=float), 3)
    else:
        Schedule.from_array(bad, 3)


def test_shape_dtype_and_k_are_validated():
    for bad in (np.zeros((3, 3), int), np.zeros(4, int), np.array([["a", "b"]])):
        with pytest.raises(ValueError, match=r"^schedule"):
            Schedule.from_array(bad, 3)
    with pytest.raises(ValueError, match=r"^K"):
        Schedule.from_array(SCH, 0)
    assert Schedule.violations(np.zeros((3, 3)), 3) == 9


def test_option_index_round_trip():
    # options: OMA users 0, 1, 2, then the ordered pairs
    u1 = np.array([0, 1, 2, 0, 0, 1, 1, 2, 2])
    u2 = np.array([-1, -1, -1, 1, 2, 0, 2, 0, 1])
    s = Schedule.from_array(SCH, 3)
    idx = s.option_index(u1, u2)
    np.testing.assert_array_equal(idx, [0, 6, -1, 8])
    assert Schedule.from_options(idx, u1, u2, 3) == s
    assert Schedule.idle(4, 3) == Schedule.from_options(np.full(4, -1), u1, u2, 3)
    # a pair that is not an option is an error, not a silent wrong index
    with pytest.raises(ValueError, match=r"^schedule: slot 1"):
        s.option_index(u1[:3], u2[:3])
