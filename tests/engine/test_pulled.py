"""The pulled-chain model: the paper's orderings, the settled force, stability."""

import numpy as np
import pytest

from engine import PulledChainScene, SceneError, run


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
    peaks = [_peak(length=L, stiffness=0.3)[:2] for L in (10, 20, 30)]
    assert peaks[0][0] < peaks[1][0] < peaks[2][0]
    assert peaks[0][1] < peaks[1][1] < peaks[2][1]


def test_softer_chains_peak_later_with_nearly_the_same_height():
    """The paper reports higher peaks for softer chains; this model, literally read, gives the
    later peaks but not the higher ones (heights agree within ~6%, softer slightly lower).
    Pinned here so that a change of the model that alters it is seen; see the report."""
    peaks = [_peak(length=30, stiffness=k)[:2] for k in (0.3, 0.2, 0.1)]
    assert peaks[0][1] < peaks[1][1] < peaks[2][1]
    heights = np.array([p[0] for p in peaks])
    assert heights.max() / heights.min() < 1.1


@pytest.mark.parametrize("L", [10, 30])
def test_long_time_force_is_the_drag_of_the_aligned_chain(L):
    s = PulledChainScene(length=L, stiffness=0.3, duration=6000.0)
    r = run(s)
    assert r.F_tot[-1] == pytest.approx(s.damping * s.velocity * (L - 1), rel=0.02)


def test_stable_over_the_figure_ranges_and_ten_times_stiffer():
    for k in (0.1, 0.2, 0.3, 3.0):
        r = run(PulledChainScene(length=30, stiffness=k, duration=500.0))
        assert np.all(np.isfinite(r.F_tot))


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
