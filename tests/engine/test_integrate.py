"""The integrator against exact solutions, and each blow-up alarm on its own.

The systems are hand-built packings run through the engine's own model and its time loop: disks
far apart (no contact) for the free particle, two bonded beads for the oscillator."""

import math

import numpy as np
import pytest

from chainshear.engine import Chains, InstabilityError, Numerics, Packing, Protocol, Scene, SceneError, dt_bound
from chainshear.engine.sheared import ShearedPacking
from chainshear.engine.status import TEXT, Status


def _sparse(n_side=4, spacing=6.8, chain=0):
    """n_side^2 disks of radius 1 on a square grid ``spacing`` apart (no contacts); the first
    ``chain`` of them form a chain along x at rest length 2 apart (the rest stay on the grid)."""
    L = n_side * spacing
    g = (np.arange(n_side) + 0.5) * spacing
    pos = np.array([[x, y] for y in g for x in g])
    rad = np.ones(len(pos))
    starts, lens = np.zeros(0, np.int64), np.zeros(0, np.int64)
    if chain:
        pos[:chain] = [[g[0] + 2.0 * k, 0.5 * L] for k in range(chain)]  # between two grid rows
        starts, lens = np.array([0]), np.array([chain])
    return Packing(pos=pos, rad=rad, box=(L, L), chain_start=starts, chain_len=lens)


def _model(scene, packing):
    m = ShearedPacking(scene, packing)
    m.drive = m.drive._replace(protocol=0, rate=0.0)  # no shear: the box is at rest
    return m


SCENE = Scene(n_particles=16, phi=0.1, radii=(1.0, 1.0), protocol=Protocol(rate=0.01, strain=0.01))


@pytest.mark.parametrize("eta, dt", [(10.0, 0.005), (1.0, 0.02), (0.0, 0.01)])
def test_a_free_damped_particle_decays_by_the_mid_step_factor(eta, dt):
    """No force: v(n+1/2) = v(n-1/2) (1 - c) / (1 + c), c = eta dt / 2m, exactly (the damping is
    taken at mid-step); it matches exp(-eta t / m) to O((eta dt)^2); positions move by dt v."""
    scene = SCENE.replace(damping=eta, numerics=Numerics(dt=dt))
    m = _model(scene, _sparse())
    rng = np.random.default_rng(1)
    m.vel[:] = rng.normal(0.0, 0.05, m.vel.shape)
    v0, x0 = m.vel.copy(), m.pos.copy()
    n = 40
    m.advance(n)
    c = eta * dt / 2.0
    factor = ((1.0 - c) / (1.0 + c)) ** n
    np.testing.assert_allclose(m.vel, v0 * factor, rtol=1e-12, atol=1e-16)
    exact = math.exp(-eta * n * dt)
    assert abs(factor - exact) <= (eta * dt) ** 2 * n * dt * eta + 1e-15
    moved = np.sum([((1.0 - c) / (1.0 + c)) ** k for k in range(1, n + 1)]) * dt
    disp = (m.pos - x0 + 0.5 * m.Lx) % m.Lx - 0.5 * m.Lx
    np.testing.assert_allclose(disp, v0 * moved, rtol=1e-10, atol=1e-14)


def _oscillator(dt, t_end, eta=0.5, kc=0.01, amplitude=0.2):
    """Two bonded beads started at rest, stretched by ``amplitude``: the bond length's deviation
    at integer steps, against the exact damped oscillation x'' = -(2 k_b/m) x - (eta/m) x'."""
    scene = SCENE.replace(damping=eta, chains=Chains(count=1, length=2, stiffness=kc),
                          numerics=Numerics(dt=dt))
    pk = _sparse(chain=2)
    pk.pos[1, 0] += amplitude
    m = _model(scene, pk)
    kb = kc * scene.contact_stiffness
    w0 = math.sqrt(2.0 * kb / scene.mass)
    g = eta / (2.0 * scene.mass)
    wd = math.sqrt(w0 * w0 - g * g)
    steps = int(round(t_end / dt))
    every = max(1, steps // 50)
    err = 0.0
    for k in range(0, steps, every):
        if k:
            m.advance(every)
        t = m.step * dt
        x = np.hypot(*(m.pos[1] - m.pos[0])) - 2.0
        exact = amplitude * math.exp(-g * t) * (math.cos(wd * t) + g / wd * math.sin(wd * t))
        err = max(err, abs(x - exact))
    return err


def test_a_damped_oscillator_follows_the_exact_solution_and_converges():
    """The bond's damped oscillation over ~5 periods: the error falls with dt at the measured
    order.  The order is 1, not 2: the leap-frog starts from v(-dt/2) = 0 for a packing at rest,
    where the exact v(-dt/2) is (dt/2) a(0); a half kick from the initial forces makes it second
    order (measured by hand: errors 8.1e-5, 2.0e-5, 5.1e-6, 50x smaller at dt = 0.02).  The test
    pins the order, so a change to the start or to the damping shows here."""
    errs = [_oscillator(dt, 12.0) for dt in (0.02, 0.01, 0.005)]
    assert errs[0] < 0.05 * 0.2  # within 5% of the amplitude at the coarsest step
    orders = [math.log2(errs[k] / errs[k + 1]) for k in range(2)]
    assert all(0.85 < o < 1.15 for o in orders), orders


def _blow_up(mutate, scene=SCENE, packing=None):
    m = _model(scene, packing or _sparse())
    mutate(m)
    with pytest.raises(InstabilityError) as err:
        m.advance(5)
    return err.value


def test_each_alarm_fires_on_its_own():
    e = _blow_up(lambda m: m.vel.__setitem__((3, 0), np.nan))
    assert e.reason == TEXT[Status.NONFINITE] and e.step == 0
    e = _blow_up(lambda m: m.vel.__setitem__((3, 0), 25.0))  # vmax = 20 x max(rate Ly, 1) = 20
    assert e.reason == TEXT[Status.SPEED]
    pk = _sparse()
    pk.pos[1] = pk.pos[0] + [0.1, 0.0]  # centres 0.1 apart: closer than (1 - 0.9) x 2
    e = _blow_up(lambda m: None, packing=pk)
    assert e.reason == TEXT[Status.OVERLAP]
    for e in (e,):
        assert e.suggested_dt < SCENE.numerics.dt and "numerics.dt" in str(e)


def test_just_below_the_alarms_nothing_fires():
    m = _model(SCENE, _sparse())
    m.vel[3, 0] = 19.0  # below the speed alarm; the particle flies free across the box
    m.advance(5)
    pk = _sparse()
    pk.pos[1] = pk.pos[0] + [0.25, 0.0]  # overlap just inside the alarm's 0.9 of the contact distance
    m = _model(SCENE.replace(numerics=Numerics(dt=0.001)), pk)
    m.advance(1)


def test_the_dt_guard_refuses_just_above_its_limit_and_accepts_just_below():
    base = Scene(n_particles=256, chains=Chains(count=1, length=12, stiffness=20.0))
    limit = base.numerics.dt_safety * dt_bound(base)
    ok = base.replace(numerics=Numerics(dt=limit * (1 - 1e-9)))
    assert ok.numerics.dt < limit
    with pytest.raises(SceneError) as err:
        base.replace(numerics=Numerics(dt=limit * (1 + 1e-9)))
    assert err.value.field == "numerics.dt"
