import pytest

from cnc_core.timebase import period_ns, stamp_to_tick, tick_to_stamp


def test_stamp_conversion_is_exact():
    assert tick_to_stamp(0, 1_000_000) == (0, 0)
    assert tick_to_stamp(1234, 1_000_000) == (1, 234_000_000)
    for k in (0, 1, 999, 1000, 123456789):
        assert stamp_to_tick(*tick_to_stamp(k, 1_000_000), 1_000_000) == k
        assert stamp_to_tick(*tick_to_stamp(k, 250_000), 250_000) == k


def test_a_stamp_half_a_period_off_rounds_to_the_nearest_tick():
    assert stamp_to_tick(0, 1_499_999, 1_000_000) == 1
    assert stamp_to_tick(0, 1_500_000, 1_000_000) == 2


def test_period_in_nanoseconds():
    assert period_ns(0.001) == 1_000_000
    assert period_ns(0.00025) == 250_000
    with pytest.raises(ValueError, match="sample_period_s"):
        period_ns(0.0)
