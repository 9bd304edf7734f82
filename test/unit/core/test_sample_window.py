"""The timing window the controller's status reads: against numpy's percentiles and a per-tick count."""

from __future__ import annotations

import numpy as np
import pytest

from fsp_ros.core.sample_window import SampleWindow, missed_percent


def test_a_window_holds_the_newest_samples_in_order() -> None:
    window = SampleWindow(5)
    for value in range(1, 4):
        window.append(float(value))
    assert len(window) == 3
    np.testing.assert_array_equal(window.values(), [1.0, 2.0, 3.0])
    for value in range(4, 13):
        window.append(float(value))
    assert len(window) == 5
    np.testing.assert_array_equal(window.values(), [8.0, 9.0, 10.0, 11.0, 12.0])
    np.testing.assert_array_equal(window.values(2), [11.0, 12.0])
    np.testing.assert_array_equal(window.values(50), [8.0, 9.0, 10.0, 11.0, 12.0])
    assert window.values(0).size == 0
    window.clear()
    assert len(window) == 0 and window.values().size == 0
    window.append(5.0)
    np.testing.assert_array_equal(window.values(), [5.0])


@pytest.mark.parametrize("count", [1, 2, 7, 2000, 3333])
def test_percentiles_are_numpys_over_the_samples_held(count: int) -> None:
    samples = np.random.default_rng(count).lognormal(-7.0, 0.5, count)
    window = SampleWindow(2000)
    for value in samples:
        window.append(float(value))
    held = samples[-2000:]
    quantiles = (0.0, 50.0, 99.0, 100.0)
    np.testing.assert_allclose(window.percentiles(*quantiles), np.percentile(held, quantiles), rtol=1e-12)


def test_an_empty_window_has_no_percentiles_and_a_size_is_at_least_one() -> None:
    assert SampleWindow(3).percentiles(50.0, 99.0) == ()
    with pytest.raises(ValueError, match="at least one sample"):
        SampleWindow(0)


def test_missed_ticks_are_counted_from_the_intervals() -> None:
    rate = 1000.0
    rng = np.random.default_rng(4)
    intervals = rng.choice([0.0009, 0.001, 0.00149, 0.0016, 0.0031, 0.0004], size=500)
    expected_due = 0
    expected_missed = 0
    for interval in intervals:  # each interval: one tick, and the periods it skipped
        periods = max(1, int(np.floor(interval * rate + 0.5)))
        expected_due += periods
        expected_missed += periods - 1
    assert missed_percent(intervals, rate) == pytest.approx(100.0 * expected_missed / expected_due)
    assert missed_percent(np.full(10, 0.001), rate) == 0.0
    assert missed_percent(np.array([0.003]), rate) == pytest.approx(100.0 * 2 / 3)
    assert missed_percent(np.array([]), rate) == 0.0
