"""The extended command governor controller (controllers/ecg.py): its parameters and fault injection."""

from __future__ import annotations

import pytest

from dualstage.controllers.ecg import Params


def test_params_accept_their_ranges_edges_included():
    """The fault fraction is a probability (0 and 1 allowed), the deadline a duration (0: none)."""
    for fraction in (0.0, 1.0):
        assert Params(fault_fraction=fraction).fault_fraction == fraction
    assert Params(deadline_s=0.0).deadline_s == 0.0
    assert Params(qp="reference", eq21="interval_end", fault_kind="timeout").fault_kind == "timeout"


@pytest.mark.parametrize(
    "field, value",
    [("fault_fraction", -0.25), ("fault_fraction", 1.25), ("deadline_s", -1e-3), ("qp", "slow"), ("eq21", "later"), ("fault_kind", "crash")],
)
def test_params_refuse_values_outside_them_by_name(field, value):
    with pytest.raises(ValueError, match=f"^{field}: must be"):
        Params(**{field: value})
