"""The pulled-chain model: the paper's orderings, the drag laws, the settled force, stability."""

import numpy as np
import pytest

from chainshear.engine import PulledChainScene, SceneError, run
from chainshear.engine.pulled import DRAG_LAWS, PulledParams, pulled_time_loop


def _peak(**kw):
    r = run(PulledChainScene(**kw))
    F, t = r.F_tot, r.samples["force"]["time"]
    i = int(np.argmax(F))
    return F[i], t[i], r


def test_force_rises_peaks_and_drops_as_the_chain_swings_behind():
    F, t, r = _peak(length=30, stiffness=0.3)
    assert 0 < t < r.samples["force"]["time"][-1] / 2
    assert r.F_tot[-1] < 0.6 * F
    assert r.f_perp[0] == pytest.approx(1.0) and r.f_perp[-1] < 0.05


def test_longer_chains_peak_higher_and_later():
    """Regression pin of Fig. 4d at the default point (c = 1, eta = 0.02, v_x = 0.3, k_c = 0.3)."""
    peaks = [_peak(length=L, stiffness=0.3)[:2] for L in (10, 20, 30)]
    assert peaks[0][0] < peaks[1][0] < peaks[2][0]
    assert peaks[0][1] < peaks[1][1] < peaks[2][1]


def test_softer_chains_peak_higher_and_later():
    """Regression pin of Fig. 4c (k_c = 0.3 -> 0.2 -> 0.1 at L = 30, projected drag law) at the
    default point c = 1, eta = 0.02, v_x = 0.3, chosen where the ordering holds.  It is not a
    test of the claim over a range: the scan in engine/pulled.py's docstring (c 0.5-4, eta
    0.01-0.1, v_x 0.1-1) found it "almost everywhere", and not at eta = 0.01 above k_c ~ 1."""
    peaks = [_peak(length=30, stiffness=k, duration=4000.0)[:2] for k in (0.3, 0.2, 0.1)]
    assert peaks[0][1] < peaks[1][1] < peaks[2][1]
    assert peaks[0][0] < peaks[1][0] < peaks[2][0]
    assert peaks[2][0] > 1.05 * peaks[0][0]


@pytest.mark.parametrize("drag", [0.5, 2.0])
@pytest.mark.parametrize("damping", [0.02, 0.05])
@pytest.mark.parametrize("velocity", [0.1, 0.3, 1.0])
def test_softer_chains_peak_later_over_a_grid_of_drag_damping_and_velocity(drag, damping, velocity):
    """Fig. 4c's claim over a grid of the model's free parameters (c, eta, v_x), not at one point:
    k_c = 0.3 -> 0.2 -> 0.1 (L = 30, projected law) peak later everywhere, and higher everywhere
    but at the slowest pull with the strongest damping (c = 0.5, eta = 0.05, v_x = 0.1), where
    the three heights agree within 0.5 % (0.648, 0.647, 0.650: measured, 2026-12-17).  Every
    peak lies inside the run (not at its end)."""
    duration = 8000.0
    peaks = [_peak(length=30, stiffness=k, drag=drag, damping=damping, velocity=velocity, duration=duration)[:2]
             for k in (0.3, 0.2, 0.1)]
    times = [t for _, t in peaks]
    heights = [F for F, _ in peaks]
    assert times[0] < times[1] < times[2] < 0.9 * duration
    if (drag, damping, velocity) == (0.5, 0.05, 0.1):
        assert max(heights) / min(heights) < 1.01
    else:
        assert heights[0] < heights[1] < heights[2]


@pytest.mark.parametrize("orientation", [60.0, 120.0])
def test_softer_chains_peak_higher_and_later_from_a_tilted_start(orientation):
    """Regression pin: the same ordering from tilted starts at the default point."""
    peaks = [_peak(length=30, stiffness=k, orientation=orientation, duration=6000.0)[:2] for k in (0.3, 0.1)]
    assert peaks[0][0] < peaks[1][0] and peaks[0][1] < peaks[1][1]


def test_initial_shape_is_straight_at_the_orientation():
    """Bottom minus top is -(L-1) r0 (cos, sin) of the orientation: 60 degrees starts behind the
    driven bead (-x), 180 ahead of it, 90 straight down; the bottom bead starts at y = 0."""
    for th, bottom in ((90.0, (0.0, -9.0)), (60.0, (-4.5, -4.5 * 3 ** 0.5)), (180.0, (9.0, 0.0))):
        p = PulledChainScene(length=10, orientation=th).initial_positions()
        assert np.allclose(np.hypot(*np.diff(p, axis=0).T), 1.0)
        assert p[0, 0] == 0.0 and np.allclose(p[-1] - p[0], bottom) and abs(p[-1, 1]) < 1e-12
    assert np.all(PulledChainScene(length=10).initial_positions()[:, 0] == 0.0)  # exactly vertical
    with pytest.raises(SceneError) as err:
        PulledChainScene(orientation=200.0)
    assert err.value.field == "orientation"


def test_the_literal_drag_law_gives_later_but_not_higher_peaks():
    """The paper's f ∝ δy v_x read literally (no drag against vertical motion): softer chains
    peak later at nearly the same height, softer slightly lower.  Pinned so that the reason for
    the projected default stays visible; see engine/pulled.py.  A regression pin at one point
    (eta = 0.1, v_x = 0.1); the scan over c, eta, v_x behind the claim is in that docstring."""
    kw = dict(length=30, drag_law="horizontal", bottom_drag="none", damping=0.1, velocity=0.1, duration=4000.0)
    peaks = [_peak(stiffness=k, **kw)[:2] for k in (0.3, 0.2, 0.1)]
    assert peaks[0][1] < peaks[1][1] < peaks[2][1]
    heights = np.array([p[0] for p in peaks])
    assert heights[2] < heights[0] and heights.max() / heights.min() < 1.1


@pytest.mark.parametrize("law, drag_x, drag_y", [("projected", "dy", "dx"), ("horizontal", "dy", None),
                                                  ("isotropic", "dy", "dy")])
def test_drag_law_uses_the_segment_extent_it_names(law, drag_x, drag_y):
    """One step from a chain at rest length (no spring force): each bead's velocity decays by the
    mid-step factor of eta + c * (extent of its lower segment) on each axis."""
    n, dt, c, eta = 4, 0.05, 2.0, 0.1
    seg = np.array([0.6, -0.8])  # |dx| = 0.6, |dy| = 0.8, length 1
    pos = np.array([[0.0, 10.0] + i * seg for i in range(n)])
    vel = np.tile([0.3, -0.2], (n, 1))
    v0 = vel.copy()
    assert pulled_time_loop(pos, vel, 0, 1, PulledParams(dt, 1.0, 0.3, 1.0, c, eta, 0.0, 10.0, True, DRAG_LAWS[law])) == 0
    ext = {"dx": 0.6, "dy": 0.8, None: 0.0}
    for axis, name in ((0, drag_x), (1, drag_y)):
        g = (eta + c * ext[name]) * dt / 2
        np.testing.assert_allclose(vel[1:, axis], v0[1:, axis] * (1 - g) / (1 + g), rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("L", [10, 30])
def test_long_time_force_is_the_drag_of_the_aligned_chain(L):
    s = PulledChainScene(length=L, stiffness=0.3, duration=40000.0)
    r = run(s)
    assert r.F_tot[-1] == pytest.approx(s.damping * s.velocity * (L - 1), rel=0.01)
    assert r.f_perp[-1] < 1e-3


def test_bottom_bead_without_drag_keeps_fluttering():
    """With the projected law, a bottom bead that feels only eta (bottom_drag = "none") keeps
    oscillating behind the chain and F_tot never settles: why "upper" is the default."""
    s = PulledChainScene(length=10, bottom_drag="none", duration=12000.0)
    assert abs(run(s).F_tot[-1] - s.damping * s.velocity * (s.length - 1)) > 0.5 * s.damping * s.velocity * 9


@pytest.mark.parametrize("law", ["projected", "horizontal"])
def test_stable_over_the_figure_ranges_and_ten_times_stiffer(law):
    """The whole default run, every L and k_c of the figures and k_c = 3, at the default dt: finite,
    bounded by the drag of a rigid perpendicular chain moving with the bead (c + eta) v (L - 1)
    with room for inertia, and settling below its peak."""
    for L, k in [(10, 0.3), (20, 0.3), (30, 0.1), (30, 0.2), (30, 0.3), (30, 3.0)]:
        s = PulledChainScene(length=L, stiffness=k, drag_law=law)
        F = run(s).F_tot
        assert np.all(np.isfinite(F))
        assert F.max() < 2 * (s.drag + s.damping) * s.velocity * (L - 1)
        assert F[-1] < F.max()


def test_too_large_dt_is_refused():
    with pytest.raises(SceneError) as err:
        PulledChainScene(stiffness=30.0, dt=0.5)
    assert err.value.field == "dt"


def test_continued_pulled_run_equals_uninterrupted():
    s = PulledChainScene(length=10, duration=300.0)
    full = run(s)
    saved = []
    run(s, on_checkpoint=saved.append, checkpoint_every=70.0)
    cont = run(s, checkpoint=saved[1])
    assert np.array_equal(full.F_tot, cont.F_tot) and np.array_equal(full.f_perp, cont.f_perp)


def test_runs_only_its_own_effects_and_declared_observables():
    """No contact search, no Lees-Edwards stepping, no packing: in a fresh interpreter a pulled
    run compiles none of the sheared-packing kernels; only declared observables are recorded."""
    import subprocess
    import sys

    code = ("from chainshear.engine import PulledChainScene, run, integrate, partition\n"
            "r = run(PulledChainScene(length=5, duration=10.0, observables={'force': {'every': 1.0}, 'f_perp': None}))\n"
            "print(sorted(r.samples), len(integrate.time_loop.signatures), len(partition.build.signatures))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["['force']", "0", "0"]
