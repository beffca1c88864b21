"""The Monte-Carlo summary: rates per controller, for the recipes or for the names asked."""

from __future__ import annotations

import pytest

from visalign_opt.exceptions import ParameterError
from visalign_opt.metrics import summarise


def _row(controller: str, success: bool, cycles: int, tact: float) -> dict:
    return {"controller": controller, "success": success, "cycles": cycles, "tact_s": tact,
            "true_within_tolerance": success}


ROWS = [_row("qp3-U", True, 1, 0.3), _row("qp3-U", True, 2, 0.5), _row("qp3-U", False, 5, 1.0),
        _row("qp3-U", True, 1, 0.4), _row("qp3-X", False, 5, 2.0), _row("qp4", True, 1, 0.2)]


def test_summary_of_named_controllers_counts_their_rows_only_in_the_order_asked():
    """qp3-X then qp3-U: 0 of 1 and 3 of 4 aligned, one move 2 of 4; tact p50 of the aligned."""
    x, u = summarise(ROWS, controllers=["qp3-X", "qp3-U"])
    assert (x["controller"], x["runs"], x["success_rate"], x["tact_p50_s"]) == ("qp3-X", 1, 0.0,
                                                                                 None)
    assert (u["controller"], u["runs"], u["success_rate"]) == ("qp3-U", 4, 0.75)
    assert u["true_success_rate"] == 0.75 and u["one_move_rate"] == 0.5
    assert u["tact_p50_s"] == pytest.approx(0.4)  # median of 0.3, 0.5, 0.4
    assert [s["controller"] for s in summarise(ROWS)] == ["qp4"]  # the recipes by default


@pytest.mark.parametrize("bad", ["qp3-U", [1, 2], 3])
def test_controllers_must_be_a_sequence_of_names(bad):
    """A string, numbers or a number are refused with a ParameterError."""
    with pytest.raises(ParameterError, match="controllers"):
        summarise(ROWS, controllers=bad)
