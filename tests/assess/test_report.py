"""dsgen.assess.report's table cells."""

from __future__ import annotations

from dsgen.assess.report import baseline_ms


def test_a_baseline_over_the_network_time_is_marked_and_a_same_time_one_is_not():
    """Its cheapest setting still over the network's time reads '(over)'; within it, or with no
    baseline timed at all, the cell is the bare figure."""
    assert baseline_ms({"same_time": False, "baseline_ms": 325.04}) == "325.0 (over)"
    assert baseline_ms({"same_time": True, "baseline_ms": 90.0}) == "90.0"
    assert baseline_ms({"same_time": False, "baseline_ms": None}) == "-"
