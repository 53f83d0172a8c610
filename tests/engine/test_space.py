"""Lees-Edwards geometry against hand calculations (signs are where LE codes go wrong)."""

import numpy as np
import pytest

from chainshear.engine.space import displacement, strain_and_rate, wrap_particles, wrapped_offset


def test_pair_across_top_takes_offset_image():
    Lx = Ly = 10.0
    off = 3.0
    # i near the top at x=5, j near the bottom at x=2: j's image above sits at x = 2 + 3 = 5
    dx, dy = displacement(5.0, 9.5, 2.0, 0.5, Lx, Ly, off)
    assert dx == pytest.approx(0.0)
    assert dy == pytest.approx(-1.0)
    # and the reverse pair is the exact negative
    dx2, dy2 = displacement(2.0, 0.5, 5.0, 9.5, Lx, Ly, off)
    assert (dx2, dy2) == pytest.approx((-dx, -dy))


def test_minimum_image_in_x_after_offset():
    dx, dy = displacement(0.5, 9.8, 9.0, 0.2, 10.0, 10.0, 2.0)
    # j's image above at x = 9 + 2 = 11 -> periodic 1.0; r_i - r_j = 0.5 - 1.0
    assert dx == pytest.approx(-0.5)
    assert dy == pytest.approx(-0.4)


def test_wrap_shifts_position_and_velocity_with_correct_signs():
    pos = np.array([[4.0, 10.2], [4.0, -0.3]])
    vel = np.array([[1.0, 0.5], [1.0, -0.5]])
    wrap_particles(pos, vel, 10.0, 10.0, 3.0, 0.7)
    # leaving through the top: re-enters at the bottom, x - offset, v_x - rate*Ly
    assert pos[0] == pytest.approx([1.0, 0.2])
    assert vel[0, 0] == pytest.approx(0.3)
    # leaving through the bottom: x + offset, v_x + rate*Ly
    assert pos[1] == pytest.approx([7.0, 9.7])
    assert vel[1, 0] == pytest.approx(1.7)


def test_offset_wraps_modulo_box():
    assert wrapped_offset(50.0, 64.0, 64.0) == pytest.approx((50 * 64) % 64.0)
    assert 0.0 <= wrapped_offset(12.3456, 64.0, 64.0) < 64.0


def test_cyclic_triangle_wave():
    A, rate = 0.5, 0.1
    period = 4 * A / rate
    for t, want, wr in [(0, 0, rate), (0.25 * period, A, None), (0.5 * period, 0.0, -rate),
                        (0.75 * period, -A, None), (period * 0.9, -0.4 * A, rate)]:
        g, r = strain_and_rate(t, 1, rate, A, 0.0)
        assert g == pytest.approx(want, abs=1e-9)
        if wr is not None:
            assert r == pytest.approx(wr)
    assert strain_and_rate(3.0, 0, rate, A, 0.0) == pytest.approx((0.3, rate))


def test_a_ramped_rate_rises_linearly_and_the_strain_then_lags_by_the_ramp():
    """A steady run's ramp: the rate rises from 0 to ``rate`` over t_r, the strain is its
    integral (continuous, with a continuous rate), and afterwards ``rate * t - ramp``; with no
    ramp the strain is ``rate * t`` bit for bit (the regression reference holds it)."""
    from chainshear.engine import Protocol

    p = Protocol(rate=0.05, strain=1.0, ramp=0.1)
    tr = p.ramp_time
    assert tr == pytest.approx(4.0)
    for t in (0.0, 1.0, 2.0, 3.999):
        g, r = strain_and_rate(t, 0, p.rate, 1.0, tr)
        assert r == pytest.approx(p.rate * t / tr)
        assert g == pytest.approx(0.5 * p.rate * t * t / tr)
    for t in (4.0, 5.0, 20.0):
        assert strain_and_rate(t, 0, p.rate, 1.0, tr) == pytest.approx((p.rate * t - p.ramp, p.rate))
    below, above = strain_and_rate(tr - 1e-9, 0, p.rate, 1.0, tr), strain_and_rate(tr, 0, p.rate, 1.0, tr)
    assert below == pytest.approx(above, abs=1e-9)
    for t in (0.0, 0.3, 17.0, 123.456):
        assert strain_and_rate(t, 0, 0.05, 1.0, 0.0) == (0.05 * t, 0.05)
    # the protocol's clock inverts it: rate x the time at which a strain is reached
    for g in (0.0, 0.02, 0.1, 0.5, 1.0):
        t = p.elapsed(g) / p.rate
        assert strain_and_rate(t, 0, p.rate, 1.0, tr)[0] == pytest.approx(g, abs=1e-12)
