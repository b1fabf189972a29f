"""The tracking error (components.core.metrics) on known inputs with hand-computed answers."""

from __future__ import annotations

import numpy as np
import pytest

from components.core.metrics import (
    SECOND_HALF,
    WHOLE_SPAN,
    tracking_error,
    tracking_error_of,
)

S = 1_000_000_000  # ns per s


def line(t_s):
    """Reference along x at 0.1 m/s: p_d(t) = (0.1 t, 0)."""
    t_s = np.asarray(t_s, dtype=float)
    return np.column_stack([0.1 * t_s, np.zeros_like(t_s)])


def ns(t_s) -> np.ndarray:
    return np.rint(np.asarray(t_s, dtype=float) * S).astype(np.int64)


REF_S = np.arange(0.0, 11.0)  # 0, 1, ..., 10 s: span 10 s, midpoint 5 s


def test_a_constant_3_mm_offset_gives_3_mm():
    tq = np.arange(0.0, 10.01, 0.25)  # between the reference samples too
    for offset in ([0.003, 0.0], [0.0, -0.003]):
        err = tracking_error(ns(REF_S), line(REF_S), ns(tq), line(tq) + offset, window=WHOLE_SPAN)
        assert err.samples == tq.size
        assert err.e_rms == pytest.approx(0.003, abs=1e-12)
        assert err.e_max == pytest.approx(0.003, abs=1e-12)
        assert err.tracked_s == pytest.approx(10.0)
        np.testing.assert_array_equal(err.t, ns(tq))
        np.testing.assert_allclose(err.e, 0.003, atol=1e-12)


def test_p_d_is_interpolated_between_the_reference_samples():
    # Two reference samples: (0, 0) at 0 s and (1, 0) at 10 s. At 7.5 s p_d = (0.75, 0); the
    # truth (0.753, 0.004) is 3-4-5 mm off. (The previous sample would give 0.25 m.)
    err = tracking_error(
        [0, 10 * S], [[0.0, 0.0], [1.0, 0.0]], [ns(7.5)], [[0.753, 0.004]], window=WHOLE_SPAN
    )
    assert err.samples == 1
    assert err.e_max == pytest.approx(0.005, abs=1e-12)
    assert err.e_rms == pytest.approx(0.005, abs=1e-12)


def test_rms_and_max_by_hand():
    # Errors 1, 5, 5, 7 mm (in y) at 6, 7, 8.5, 10 s: rms = sqrt((1 + 25 + 25 + 49) / 4) = 5 mm.
    tq = np.array([6.0, 7.0, 8.5, 10.0])
    p = line(tq) + np.column_stack([np.zeros(4), [0.001, -0.005, 0.005, 0.007]])
    err = tracking_error(ns(REF_S), line(REF_S), ns(tq), p)
    assert err.samples == 4
    assert err.e_rms == pytest.approx(0.005, abs=1e-12)
    assert err.e_max == pytest.approx(0.007, abs=1e-12)
    assert err.figures() == {
        "samples": 4,
        "e_rms": err.e_rms,
        "e_max": err.e_max,
        "tracked_s": pytest.approx(10.0),
    }


def test_samples_outside_the_reference_span_are_excluded():
    tq = np.array([-1.0, 2.0, 10.0, 10.5])
    p = line(tq) + np.array([0.0, 0.002])
    p[0] += 1.0  # before the first reference: not used
    p[3] += 1.0  # after the last reference: not used
    err = tracking_error(ns(REF_S), line(REF_S), ns(tq), p, window=WHOLE_SPAN)
    assert err.samples == 2
    np.testing.assert_array_equal(err.t, ns([2.0, 10.0]))
    assert err.e_max == pytest.approx(0.002, abs=1e-12)


def test_the_default_window_is_the_second_half_of_the_reference_span():
    # Span 0..10 s: the second half is 5..10 s, both ends included.
    tq = np.array([1.0, 4.999, 5.0, 7.0, 10.0])
    p = line(tq) + np.column_stack([np.zeros(5), [0.1, 0.1, 0.002, 0.004, 0.004]])
    err = tracking_error(ns(REF_S), line(REF_S), ns(tq), p)
    assert SECOND_HALF == (0.5, 1.0)
    assert err.samples == 3
    np.testing.assert_array_equal(err.t, ns([5.0, 7.0, 10.0]))
    assert err.e_rms == pytest.approx(np.sqrt((4 + 16 + 16) / 3) * 1e-3, abs=1e-12)
    assert err.e_max == pytest.approx(0.004, abs=1e-12)
    assert err.window_ns == (5 * S, 10 * S)
    # The whole span takes the first half's 100 mm too.
    whole = tracking_error(ns(REF_S), line(REF_S), ns(tq), p, window=WHOLE_SPAN)
    assert whole.samples == 5 and whole.e_max == pytest.approx(0.1, abs=1e-12)
    # Any fraction of the span: the first half, 0..5 s.
    first = tracking_error(ns(REF_S), line(REF_S), ns(tq), p, window=(0.0, 0.5))
    np.testing.assert_array_equal(first.t, ns([1.0, 4.999, 5.0]))


def test_absolute_bounds_are_half_open_and_intersect_the_window():
    tq = np.arange(0.0, 10.01, 1.0)
    p = line(tq) + np.array([0.0, 0.001])
    p[3, 1] = 0.005  # 3 s: inside [2 s, 4 s)
    err = tracking_error(
        ns(REF_S), line(REF_S), ns(tq), p, window=WHOLE_SPAN, t_from=2 * S, t_until=4 * S
    )
    np.testing.assert_array_equal(err.t, ns([2.0, 3.0]))
    assert err.e_max == pytest.approx(0.005, abs=1e-12)
    assert err.e_rms == pytest.approx(np.sqrt((1 + 25) / 2) * 1e-3, abs=1e-12)
    # With the default window (5..10 s) the same bounds leave nothing.
    none = tracking_error(ns(REF_S), line(REF_S), ns(tq), p, t_from=2 * S, t_until=4 * S)
    assert (none.samples, none.e_rms, none.e_max) == (0, None, None)
    assert none.tracked_s == pytest.approx(10.0)


def test_inputs_in_any_order_and_epoch_times_keep_full_precision():
    # Wall-clock ns (~1.7e18) exceed float64's integer precision: the error must still be 3 mm.
    epoch = 1_700_000_000 * S + 123_456_789
    tq = np.array([9.0, 5.5, 7.25, 6.0])
    order = np.array([3, 0, 2, 1, 4, 6, 5, 7, 10, 9, 8])
    err = tracking_error(
        epoch + ns(REF_S)[order],
        line(REF_S)[order],
        epoch + ns(tq),
        line(tq) + np.array([0.003, 0.0]),
    )
    np.testing.assert_array_equal(err.t, epoch + ns([5.5, 6.0, 7.25, 9.0]))
    np.testing.assert_allclose(err.e, 0.003, atol=1e-12)


def test_no_reference_or_no_position_gives_no_error():
    one = tracking_error([0], [[0.0, 0.0]], [0], [[0.0, 0.0]])
    assert one.figures() == {"samples": 0, "e_rms": None, "e_max": None, "tracked_s": 0.0}
    assert one.window_ns is None
    empty = tracking_error(ns(REF_S), line(REF_S), [], [])
    assert empty.figures() == {
        "samples": 0,
        "e_rms": None,
        "e_max": None,
        "tracked_s": pytest.approx(10.0),
    }
    assert empty.t.size == 0 and empty.e.size == 0


def test_a_bad_window_is_refused():
    for window in ((0.6, 0.4), (-0.1, 1.0), (0.0, 1.5)):
        with pytest.raises(ValueError, match="window"):
            tracking_error(ns(REF_S), line(REF_S), [0], [[0.0, 0.0]], window=window)


def test_messages_with_the_time_their_position_was_true():
    refs = [{"t": int(t * S), "p_d": [0.1 * t, 0.0]} for t in REF_S]
    # An estimate true at 8 s (t_capture), published at 8.5 s: compared with p_d(8 s).
    est = [{"t_capture": 8 * S, "t": 8 * S + S // 2, "p": [0.8, 0.002]}]
    err = tracking_error_of(refs, est, "t_capture")
    assert err.samples == 1 and err.e_max == pytest.approx(0.002, abs=1e-12)
    # At its publication time it would be 50 mm off in x.
    late = tracking_error_of(refs, est)
    assert late.e_max == pytest.approx(np.hypot(0.05, 0.002), abs=1e-12)
