"""The plastic carpet (paper §5.2): analytic oracles and bookkeeping.

Momentum balance, one spring's period, energy of the undamped elastic carpet,
the stability bound, the substratum, state handling, queries, Mohr–Coulomb
shear, plane strain in 2D vs 3D, slopes, bad input. Grids are small (at most
about 30 x 30 masses) so that the whole file runs in seconds once the kernel
is compiled (numba caches it).
"""
import dataclasses
import math
import re

import numpy as np
import pytest

from mjsoil.soil import plate, presets
from mjsoil.soil import terrain as T
from mjsoil.soil import _carpet_kernel as K
from mjsoil.soil.carpet import Carpet, SoilDivergenceError, carpet_bytes, carpet_region
from mjsoil.soil.params import SoilParams

G = 9.81

#: an elastic, undamped soil: precompacted (see :func:`precompact`) it has an
#: elastic range far beyond any displacement used here, so nothing yields
ELASTIC = SoilParams(name="elastic", bulk_density=1600.0, layer_thickness=0.05, k_vert=3.0e7,
                     hardening="power", k_phi=1.0e12, n=1.0, k_c=1.0e9, g_shear=2.0e5,
                     tension=1.0e9, k_horiz=4.0e6, cohesion=1.0e9, friction_angle=30.0,
                     k_plane=3.0e5, dig=0.0, zeta_vert=0.0, zeta_horiz=0.0, zeta_link=0.0)
S0 = 0.01


def precompact(soil, s0=S0):
    """Put every node at rest on a plastic compaction ``s0``: the compression
    link then has the elastic range [-tension, k_phi s0^n] around w = s0
    (with S = 0 the hardening threshold is 0 and any compression yields)."""
    st = soil.state
    st.S[:] = s0
    st.H[:] = s0 ** soil.model.params.n
    st.u[2] = -s0


def elastic_energy(soil):
    """Potential energy [J] of the linear carpet on flat ground, from the
    per-area parameters: per node ``k_vert A``, ``k_horiz A``; per link
    ``g_shear dy/dx`` (vertical shear) and ``k_plane dy/dx`` (in-plane).
    The weight is carried by the anchors' preload, so gravity adds nothing."""
    m, st, p = soil.model, soil.state, soil.model.params
    A = m.dx * m.dy
    kv, kh = p.k_vert * A, p.k_horiz * A
    gx, gy = p.g_shear * m.dy / m.dx, p.g_shear * m.dx / m.dy
    kx, ky = p.k_plane * m.dy / m.dx, p.k_plane * m.dx / m.dy
    ux, uy, uz = st.u[0, 0], st.u[1, 0], st.u[2, 0]
    e = 0.5 * kv * ((-uz - st.S[0] - st.E[0]) ** 2).sum()
    e += 0.5 * kh * (ux ** 2 + uy ** 2).sum()
    e += 0.5 * gx * ((np.diff(uz, axis=1) - st.px[0][:, :-1]) ** 2).sum()
    e += 0.5 * kx * ((np.diff(ux, axis=1) - st.hx[0][:, :-1]) ** 2).sum()
    if m.dims == 3:
        e += 0.5 * gy * ((np.diff(uz, axis=0) - st.py[0][:-1]) ** 2).sum()
        e += 0.5 * ky * ((np.diff(uy, axis=0) - st.hy[0][:-1]) ** 2).sum()
    return e


def grid_laplacian(n):
    """Chain Laplacian with free ends (n x n)."""
    L = 2 * np.eye(n) - np.eye(n, k=1) - np.eye(n, k=-1)
    L[0, 0] = L[-1, -1] = 1.0
    return L


# --- momentum: action–reaction is structural ------------------------------------------

@pytest.mark.parametrize("layers", [1, 3])
@pytest.mark.parametrize("ground", ["shallow_flat", "slope"])
def test_momentum_balance_with_yielding_links_floor_and_contact(layers, ground):
    terr = T.flat(depth=0.01) if ground == "shallow_flat" else T.slope(15, azimuth_deg=30, depth=0.05)
    soil = Carpet("lete_sand", terr, extent=(-0.2, 0.2, -0.16, 0.16), cell=0.02, layers=layers)
    m, st, ct = soil.model, soil.state, soil.contact
    rng = np.random.default_rng(7)
    st.vel[:] = rng.normal(0.0, 0.3, st.vel.shape)
    soil.f_ext[:] = rng.normal(0.0, 5.0, soil.f_ext.shape)
    soil.f_ext[2] -= 10.0
    # a stiff, damped plate on a patch, descending at 5 cm/s (implicit contact)
    patch = np.zeros((m.ny, m.nx), bool)
    patch[5:10, 6:12] = True
    ct["n"][2][patch] = -1.0
    ct["k"][patch] = 100 * m.params.k_vert * m.cell_area
    ct["c"][patch] = 1.0
    ct["vn"][patch] = 0.05
    h = 0.9 * soil.dt_stable
    n_steps = 400
    p0 = soil.momentum()
    f_contact = np.zeros(3)
    soil.world_force[:] = 0.0
    touched = pushed = False
    for k in range(n_steps):
        ct["pen"][patch] = 0.003 + 0.05 * h * k + st.u[2, -1][patch]
        soil._substep(h)
        f_contact += (ct["f"][None] * ct["n"]).reshape(3, -1).sum(axis=1)
        touched |= bool((st.u[2] <= m.floor + 1e-12).any())
        pushed |= bool(ct["f"].max() > 0)
    weight = np.array([0.0, 0.0, -m.node_mass * m.gravity * m.n_masses])
    f_ext = soil.f_ext.reshape(3, -1).sum(axis=1)
    impulse = h * (n_steps * (f_ext + weight) + soil.world_force + f_contact)
    dp = soil.momentum() - p0
    scale = h * (n_steps * (np.abs(soil.f_ext).sum() + abs(weight[2]))
                 + np.abs(soil.world_force).sum() + np.abs(f_contact).sum())
    assert np.linalg.norm(dp - impulse) < 1e-9 * scale
    assert np.linalg.norm(dp - impulse) < 1e-9 * np.linalg.norm(impulse)
    # the run did exercise every nonlinear branch
    assert st.slip.max() > 0 and st.S.max() > 0
    assert np.abs(st.px).max() > 0 and np.abs(st.hx).max() > 0
    assert pushed
    if ground == "shallow_flat":
        assert touched                                       # someone reached the rock


def test_momentum_balance_through_step_and_world_force():
    """``world_force`` after ``step`` is the mean force per substep, so
    Δp = dt (Σ f_ext + weight + world_force)."""
    soil = Carpet("clay", T.slope(10), extent=(-0.1, 0.1, -0.1, 0.1), cell=0.02, layers=2)
    m, st = soil.model, soil.state
    rng = np.random.default_rng(3)
    st.vel[:] = rng.normal(0.0, 0.2, st.vel.shape)
    soil.f_ext[:] = rng.normal(0.0, 2.0, soil.f_ext.shape)
    weight = np.array([0.0, 0.0, -m.node_mass * G * m.n_masses])
    f_ext = soil.f_ext.reshape(3, -1).sum(axis=1)
    for dt in (0.01, 0.013):
        p0 = soil.momentum()
        soil.step(dt, substeps=soil.substeps_for(dt) + 2)
        dp = soil.momentum() - p0
        impulse = dt * (f_ext + weight + soil.world_force)
        assert np.linalg.norm(dp - impulse) < 1e-9 * dt * (np.abs(soil.f_ext).sum() + abs(weight[2]))


# --- one mass, one spring ------------------------------------------------------------

def test_single_mass_spring_period():
    """Setup: a 2D chain of two masses with no neighbour links (k_c =
    g_shear = k_plane = 0), zero damping, flat ground. Each mass is
    precompacted to S0 with a huge k_phi, so around w = S0 its compression
    link is a linear spring k = k_vert A (elastic range +-kφ S0 A, tension
    1 GPa); the preload carries the weight. Release it 0.1 mm from rest.
    Expected period 2π sqrt(m/k) = 2π sqrt(ρ t / k_vert), independent of A."""
    p = ELASTIC.replace(k_c=0.0, g_shear=0.0, k_plane=0.0)
    soil = Carpet(p, extent=(0.0, 0.02), cell=0.02, dims=2, width=0.03)
    assert soil.model.nx == 2
    T0 = 2 * math.pi * math.sqrt(p.bulk_density * p.layer_thickness / p.k_vert)
    w = 2 * math.pi / T0
    amp = 1e-4
    for frac, expected in ((0.02, T0), (0.9, None)):
        soil.reset()
        precompact(soil)
        soil.state.u[2] += amp
        h = frac * soil.dt_stable
        n = int(20 * T0 / h)
        z = np.empty(n)
        for i in range(n):
            soil._substep(h)
            z[i] = soil.state.u[2, 0, 0, 0] + S0
        up = np.flatnonzero((z[:-1] < 0) & (z[1:] >= 0))
        tc = h * (up + 1) - z[up] * h / (z[up + 1] - z[up])
        period = np.diff(tc).mean()
        assert len(up) >= 15
        if expected is not None:
            assert period == pytest.approx(expected, rel=0.01)
            assert np.abs(z).max() == pytest.approx(amp, rel=0.01)        # undamped
        else:
            # at a large step the symplectic-Euler dispersion relation holds:
            # sin(ω_d h / 2) = ω h / 2
            wd = 2 / h * math.asin(w * h / 2)
            assert period == pytest.approx(2 * math.pi / wd, rel=0.01)
        assert np.all(soil.state.S == S0)                                   # stayed elastic
        # the two masses are independent and identical
        np.testing.assert_array_equal(soil.state.u[2, 0, 0, 0], soil.state.u[2, 0, 0, 1])


# --- energy of the elastic, undamped carpet ---------------------------------------------

def _random_elastic_carpet(seed=0):
    soil = Carpet(ELASTIC, extent=(0.0, 0.22, 0.0, 0.22), cell=0.02)
    precompact(soil)
    rng = np.random.default_rng(seed)
    for a in range(3):
        soil.state.u[a] += rng.normal(0.0, 1e-4, soil.state.u[a].shape)
    return soil


def test_energy_bounded_for_elastic_undamped_carpet():
    soil = _random_elastic_carpet()
    m, st = soil.model, soil.state
    mass = m.node_mass
    h = 0.1 * soil.dt_stable
    energy = []
    for _ in range(2000):
        u_pot = elastic_energy(soil)
        v_before = st.vel.copy()
        soil._substep(h)
        v_mid = 0.5 * (v_before + st.vel)          # velocity at the time of x_n
        energy.append(0.5 * mass * (v_mid ** 2).sum() + u_pot)
    e = np.array(energy)
    assert e[0] > 0
    assert np.abs(e / e[0] - 1).max() < 0.01                 # bounded within 1 %
    assert abs(e[-200:].mean() / e[:200].mean() - 1) < 1e-3  # and not drifting
    assert np.all(st.S == S0) and st.slip.max() == 0.0       # nothing yielded
    assert np.abs(st.px).max() < 1e-15 and np.abs(st.hx).max() < 1e-15


def test_shadow_energy_exactly_conserved_at_large_step():
    """Symplectic Euler on a linear system conserves exactly
    H = ½ m v_{n-½}·v_{n+½} + U(x_n): a strong check that every force in the
    kernel derives from the potential written above, with forces all taken
    from the same positions (no row-order leakage)."""
    soil = _random_elastic_carpet(seed=5)
    st = soil.state
    h = 0.9 * soil.dt_stable
    H = []
    for _ in range(2000):
        u_pot = elastic_energy(soil)
        v_before = st.vel.copy()
        soil._substep(h)
        H.append(0.5 * soil.model.node_mass * (v_before * st.vel).sum() + u_pot)
    H = np.array(H)
    assert np.abs(H / H[0] - 1).max() < 1e-10


# --- stability bound ----------------------------------------------------------------------

def _omega_max_by_hand(p, dims, cell, width, layers):
    dy = cell if dims == 3 else width
    A = cell * dy
    m = p.areal_density * A
    kv = p.k_vert * A * layers
    gx = p.g_shear * dy / cell
    gy = p.g_shear * cell / dy if dims == 3 else 0.0
    kx = p.k_plane * dy / cell
    ky = p.k_plane * cell / dy if dims == 3 else 0.0
    # grid Laplacian eigenvalues < 4 per axis (< 8 in 3D, < 4 in 2D); a chain
    # of layers fixed at the bottom has eigenvalues < 4 kv
    lam = 1.0 if layers == 1 else 4.0
    w2 = max((lam * kv + 4 * gx + 4 * gy) / m, (lam * p.k_horiz * A + 4 * kx + 4 * ky) / m)
    gam = (4 * 2 * p.zeta_link * math.sqrt(gx * m) + 4 * 2 * p.zeta_link * math.sqrt(gy * m)) / m
    return math.sqrt(w2), (-gam + math.sqrt(gam ** 2 + 4 * w2)) / w2


@pytest.mark.parametrize("name, dims, layers", [("lete_sand", 3, 1), ("lete_sand", 2, 1),
                                                ("clay", 3, 3), ("dry_sand", 2, 2)])
def test_stable_dt_matches_omega_max_formula(name, dims, layers):
    p = presets.get(name)
    width = 0.3
    soil = Carpet(name, extent=(-0.1, 0.1, -0.1, 0.1) if dims == 3 else (-0.1, 0.1),
                  cell=0.02, dims=dims, width=width, layers=layers)
    w, dt = _omega_max_by_hand(p, dims, 0.02, width, layers)
    assert soil.model.omega_max() == pytest.approx(w, rel=1e-12)
    assert soil.model.stable_dt() == pytest.approx(dt, rel=1e-12)
    assert soil.dt_stable == pytest.approx(dt, rel=1e-12)
    if p.zeta_link == 0 or p.g_shear == 0:
        assert dt == pytest.approx(2 / w, rel=1e-12)
    else:
        assert dt < 2 / w                       # explicit link damping costs step


def test_omega_max_bounds_the_true_spectrum_and_is_tight():
    """The linearised vertical stiffness of an undamped n x n carpet is
    kv I + g (L ⊗ I + I ⊗ L); its top eigenvalue is below the bound and, on a
    16 x 16 grid, within 1 % of it."""
    p = ELASTIC.replace(g_shear=5.0e3, k_plane=0.0, k_horiz=1e3)
    n = 16
    soil = Carpet(p, extent=(0, 0.02 * (n - 1), 0, 0.02 * (n - 1)), cell=0.02)
    assert soil.model.nx == soil.model.ny == n
    A = 0.02 ** 2
    L = grid_laplacian(n)
    K = p.k_vert * A * np.eye(n * n) + p.g_shear * (np.kron(L, np.eye(n)) + np.kron(np.eye(n), L))
    w_true = math.sqrt(np.linalg.eigvalsh(K).max() / (p.areal_density * A))
    w_max = soil.model.omega_max()
    assert w_true <= w_max
    assert w_true > 0.99 * w_max
    # and the true bound is what the integrator obeys: 10 % past 2/ω_true diverges
    precompact(soil)
    rng = np.random.default_rng(1)
    soil.state.u[2] += rng.normal(0, 1e-5, soil.state.u[2].shape)
    with pytest.raises(SoilDivergenceError):
        for _ in range(3000):
            soil._substep(1.1 * 2 / w_true)


def test_step_refuses_unstable_substeps_and_picks_its_own():
    soil = Carpet("lete_sand", extent=(-0.1, 0.1, -0.1, 0.1), cell=0.02)
    bound = soil.dt_stable
    dt = 0.01
    k_bad = int(dt / bound)                       # dt/k_bad > bound
    assert dt / k_bad > bound
    with pytest.raises(ValueError, match="stability"):
        soil.step(dt, substeps=k_bad)
    assert soil.state.time == 0.0                 # refused before doing anything
    with pytest.raises(ValueError, match="substeps"):
        soil.step(dt, substeps=0)

    calls = []
    real = soil._substep
    soil._substep = lambda h: (calls.append(h), real(h))
    soil.f_ext[2, 3:7, 3:7] = -20e3 * soil.model.cell_area
    for _ in range(20):
        soil.step(dt)
    expected = math.ceil(dt / (0.9 * bound))
    assert len(calls) == 20 * expected
    assert all(h == pytest.approx(dt / expected) and h <= 0.9 * bound * (1 + 1e-12) for h in calls)
    assert soil.substeps_for(dt) == expected
    assert soil.state.time == pytest.approx(20 * dt)
    for name in soil.state.FIELDS:
        assert np.isfinite(getattr(soil.state, name)).all()
    assert soil.sinkage().max() > 1e-3                       # it did sink under the load


def test_unstable_step_raises_divergence_error_with_position():
    soil = _random_elastic_carpet(seed=2)
    h = 3.0 * soil.dt_stable
    with pytest.raises(SoilDivergenceError) as info:
        for _ in range(200):
            soil._substep(h)
    msg = str(info.value)
    assert "x = " in msg and "y = " in msg and "row" in msg and "col" in msg
    assert "stability bound" in msg
    # caught before the state became NaN/inf
    for name in soil.state.FIELDS:
        assert np.isfinite(getattr(soil.state, name)).all()
    # the reported mass is one that really exceeds the limit, where it says
    speed = np.abs(soil.state.vel).sum(axis=0)
    found = re.search(r"layer (\d+), row (\d+), col (\d+)", msg)
    assert found, msg
    l, j, i = (int(g) for g in found.groups())
    assert speed[l, j, i] >= 200.0
    x = float(re.search(r"x = (-?[0-9.]+) m", msg).group(1))
    assert x == pytest.approx(soil.model.x[i], abs=1e-3)


def test_kernel_refuses_arrays_of_mismatched_shapes():
    # the kernel relies on every node array having uz's shape (one row offset
    # for all): arrays that disagree step nothing and are reported
    soil = _random_elastic_carpet(seed=3)
    cs = list(soil.kernel_args())
    m = soil.model
    before = soil.state.u.copy()
    nl, ny, nx = soil.state.S.shape
    cs[9] = np.zeros((nl, ny, nx + 1))             # S, one column too many
    bad = carpet_region(0.1 * soil.dt_stable, tuple(cs), 0, m.ny, 0, m.nx, np.zeros(3))
    assert bad == K.BAD_SHAPES
    np.testing.assert_array_equal(soil.state.u, before)
    soil.f_ext = np.zeros((3, m.ny, m.nx + 1))      # through the public step too
    with pytest.raises(ValueError, match="mismatched shapes"):
        soil.step(0.1 * soil.dt_stable)


# --- the substratum --------------------------------------------------------------------

def test_floor_stops_the_surface_at_the_substratum():
    depth = 0.05
    soil = Carpet("dry_sand", T.flat(depth=depth), extent=(-0.16, 0.16, -0.16, 0.16), cell=0.02)
    m = soil.model
    xx, yy = np.meshgrid(m.x, m.y)
    load = (np.abs(xx) < 0.07) & (np.abs(yy) < 0.07)
    soil.f_ext[2][load] = -1.0e6 * m.cell_area           # 1 MPa: far past the soil's strength
    h = 0.9 * soil.dt_stable
    lowest = np.inf
    for _ in range(int(0.3 / h)):
        soil._substep(h)
        lowest = min(lowest, (soil.surface() - m.substratum).min())
    assert lowest >= -1e-12                               # never below the rock
    gap = soil.surface() - m.substratum
    assert np.abs(gap[load]).max() < 1e-12                # the loaded soil sits on it
    assert soil.sinkage()[load].min() == pytest.approx(depth, abs=1e-12)
    # at rest, the world (rock + anchors) carries the load and the weight
    soil.step(0.05)
    total = soil.f_ext.reshape(3, -1).sum(axis=1) + np.array([0, 0, -m.node_mass * G * m.n_masses])
    np.testing.assert_allclose(soil.world_force, -total, rtol=1e-6, atol=1e-6 * abs(total[2]))


def test_rock_at_the_surface_barely_moves():
    soil = Carpet("dry_sand", T.flat(depth=0.0), extent=(-0.1, 0.1, -0.1, 0.1), cell=0.02)
    m = soil.model
    xx, yy = np.meshgrid(m.x, m.y)
    load = xx ** 2 + yy ** 2 < 0.06 ** 2
    soil.f_ext[2][load] = -50e3 * m.cell_area
    for _ in range(20):
        soil.step(0.01)
        assert soil.sinkage().max() < 2e-4
    assert soil.sinkage().min() > -1e-9                    # not bounced upward either
    assert np.all(soil.plastic_deformation() == 0.0)
    assert np.isfinite(soil.state.u).all()


# --- state: reset, snapshot, determinism --------------------------------------------------

def _disturb(soil, seed):
    rng = np.random.default_rng(seed)
    m = soil.model
    soil.f_ext[:] = rng.normal(0.0, 1.0, soil.f_ext.shape)
    soil.f_ext[2] -= 8e3 * m.cell_area
    ct = soil.contact
    ct["n"][2, 2:5, 2:5] = -1.0
    ct["k"][2:5, 2:5] = 1e5
    ct["pen"][2:5, 2:5] = 1e-3


def test_reset_restores_the_pristine_state_exactly():
    soil = Carpet("lete_sand", extent=(-0.1, 0.1, -0.1, 0.1), cell=0.02)
    fresh = Carpet("lete_sand", extent=(-0.1, 0.1, -0.1, 0.1), cell=0.02)
    _disturb(soil, 0)
    for _ in range(10):
        soil.step(0.01)
    assert soil.plastic_deformation().max() > 0
    soil.reset()
    for name in soil.state.FIELDS:
        np.testing.assert_array_equal(getattr(soil.state, name), getattr(fresh.state, name))
    assert soil.state.time == 0.0
    assert np.all(soil.f_ext == 0.0)
    for key, arr in soil.contact.items():
        assert np.all(arr == 0.0), key
    # and the reset soil behaves exactly like a fresh one
    _disturb(soil, 1)
    _disturb(fresh, 1)
    for _ in range(5):
        soil.step(0.01)
        fresh.step(0.01)
    for name in soil.state.FIELDS:
        np.testing.assert_array_equal(getattr(soil.state, name), getattr(fresh.state, name))


def test_snapshot_restore_gives_bitwise_identical_continuation():
    soil = Carpet("clay", T.slope(8), extent=(-0.1, 0.1, -0.1, 0.1), cell=0.02, layers=2)
    _disturb(soil, 4)
    for _ in range(5):
        soil.step(0.01)
    snap = soil.snapshot()
    run = []
    for _ in range(10):
        soil.step(0.01)
        run.append(soil.state.copy())
    assert not np.array_equal(run[-1].u, snap.u)
    # the snapshot is a copy: stepping did not touch it
    soil.restore(snap)
    assert soil.state.time == snap.time
    for k in range(10):
        soil.step(0.01)
        for name in soil.state.FIELDS:
            np.testing.assert_array_equal(getattr(soil.state, name), getattr(run[k], name))


# --- the kernel's fast paths are exact ----------------------------------------------------

def _press(soil, seed, rows, cols):
    """Random velocities and forces, and a plate pressing into ``rows, cols``
    (contact, compaction, yielding links, slip)."""
    m, st, ct = soil.model, soil.state, soil.contact
    rng = np.random.default_rng(seed)
    st.vel[:] = rng.normal(0.0, 0.05, st.vel.shape)
    soil.f_ext[:] = rng.normal(0.0, 2.0, soil.f_ext.shape)
    soil.f_ext[2] -= rng.uniform(0, 3e4, size=(m.ny, m.nx)) * m.cell_area
    k_area = 20 * m.params.k_vert
    w = np.zeros((m.ny, m.nx), bool)
    w[rows, cols] = True
    ct["n"][0] = 0.2
    ct["n"][2] = -np.sqrt(1 - 0.04)
    ct["k"][:] = k_area * m.cell_area * w
    ct["c"][:] = 2.0 * np.sqrt(k_area * m.params.areal_density) * m.cell_area * w
    ct["vn"][:] = 0.05 * w
    return w, 0.9 * m.stable_dt(k_area)


def _pen(soil, w, k, h):
    soil.contact["pen"][:] = (soil.state.u[2, -1] + 0.05 * h * (k + 1)) * w


@pytest.mark.parametrize("dims", [2, 3])
def test_kernel_arrays_never_share_memory(dims):
    """The kernel is compiled on the premise that its arrays do not overlap
    (``_carpet_kernel._NoAlias``): keep it true of what a carpet hands it."""
    soil = Carpet("lete_sand", extent=(0, 0.2, 0, 0.1) if dims == 3 else (0, 0.2), cell=0.02,
                  dims=dims, layers=2)
    arrays = list(soil.kernel_args()) + [soil.world_force]
    for a in range(len(arrays)):
        for b in range(a):
            assert not np.shares_memory(arrays[a], arrays[b]), (a, b)


@pytest.mark.parametrize("layers", [1, 3])
def test_flat_ground_fast_path_equals_the_general_one(layers):
    """On flat ground the kernel skips reading the normals (C_FLAT): the same
    soil stepped through the general path ends bit-for-bit the same."""
    fast = Carpet("dry_sand", extent=(0, 0.4, 0, 0.3), cell=0.02, layers=layers)
    general = Carpet("dry_sand", extent=(0, 0.4, 0, 0.3), cell=0.02, layers=layers)
    assert fast.model.const[K.C_FLAT] == 1.0
    const = general.model.const.copy()
    const[K.C_FLAT] = 0.0
    general.model = dataclasses.replace(general.model, const=const)
    for soil in (fast, general):
        w, h = _press(soil, 3, slice(4, 10), slice(5, 15))
        for k in range(150):
            _pen(soil, w, k, h)
            soil._substep(h)
    assert fast.plastic_deformation().max() > 0 and (fast.state.slip > 0).any()
    for name in fast.state.FIELDS:
        np.testing.assert_array_equal(getattr(fast.state, name), getattr(general.state, name))
    np.testing.assert_array_equal(fast.contact["f"], general.contact["f"])
    slope = Carpet("dry_sand", T.slope(5), extent=(0, 0.4, 0, 0.3), cell=0.02)
    assert slope.model.const[K.C_FLAT] == 0.0


@pytest.mark.parametrize("layers", [1, 3])
def test_rock_is_exactly_where_the_floor_is_reached(layers):
    """The kernel tells rock (no soil to move or compact) by ``floor >= 0``,
    without reading the capacity: the model keeps the two in step, even where
    the soil is thinner than the height's round-off."""
    bare = T.flat(depth=lambda x, y: np.where(x < 0.1, 0.0, 0.05))
    for terr in (bare, T.flat(height=1000.0, depth=1e-14), T.slope(10, depth=0.02)):
        m = Carpet("lete_sand", terr, extent=(0, 0.2, 0, 0.1), cell=0.02, layers=layers).model
        np.testing.assert_array_equal(m.floor >= 0.0, m.capacity <= 0.0)
    assert (Carpet("lete_sand", bare, extent=(0, 0.2, 0, 0.1), cell=0.02).model.capacity == 0).any()


@pytest.mark.parametrize("cols", [(0, 2), (3, 6), (2, 9), (0, 19), (6, 21)])
def test_region_step_equals_a_carpet_cut_to_the_region(cols):
    """Rows j0:j1, columns i0:i1 of a carpet stepped alone (free edges around
    them) are a carpet of that size: same arithmetic, to the bit, narrow
    domains included (the coupler's wheels)."""
    i0, i1 = cols
    j0, j1 = 2, 9
    big = Carpet("dry_sand", extent=(0, 0.4, 0, 0.3), cell=0.02)
    small = Carpet("dry_sand", extent=(0, (i1 - i0 - 1) * 0.02, 0, (j1 - j0 - 1) * 0.02), cell=0.02)
    assert (small.model.ny, small.model.nx) == (j1 - j0, i1 - i0)
    w, h = _press(big, 5, slice(4, 8), slice(i0 + (i1 - i0) // 3, i1))
    region = (slice(None), slice(j0, j1), slice(i0, i1))
    for name in big.state.FIELDS:
        getattr(small.state, name)[...] = getattr(big.state, name)[(Ellipsis,) + region]
    small.f_ext[...] = big.f_ext[:, j0:j1, i0:i1]
    for key, arr in big.contact.items():
        small.contact[key][...] = arr[..., j0:j1, i0:i1]
    wr = w[j0:j1, i0:i1]
    cs = big.kernel_args()
    diag = np.zeros(3)
    for k in range(100):
        _pen(big, w, k, h)
        carpet_region(h, cs, j0, j1, i0, i1, diag)
        _pen(small, wr, k, h)
        small._substep(h)
    assert small.plastic_deformation().max() > 0
    for name in big.state.FIELDS:
        np.testing.assert_array_equal(getattr(big.state, name)[(Ellipsis,) + region],
                                      getattr(small.state, name))
    np.testing.assert_array_equal(big.contact["f"][j0:j1, i0:i1], small.contact["f"])
    np.testing.assert_allclose(diag, small.world_force, rtol=1e-12, atol=1e-12)


# --- queries --------------------------------------------------------------------------

def test_height_is_the_surface_at_nodes_and_bilinear_between():
    soil = Carpet("dry_sand", T.slope(5, azimuth_deg=20), extent=(-0.1, 0.12, -0.08, 0.1), cell=0.02)
    m = soil.model
    rng = np.random.default_rng(11)
    soil.f_ext[2] = -rng.uniform(0.0, 50e3, soil.f_ext[2].shape) * m.cell_area
    for _ in range(5):
        soil.step(0.01)
    z = soil.surface()
    assert np.ptp(z - m.rest_z[-1]) > 1e-3                  # a rough, deformed surface
    xx, yy = np.meshgrid(m.x, m.y)
    hz = soil.height(xx, yy)
    # interior nodes exactly; the last row/column within the clamp's 1e-6 cell
    np.testing.assert_allclose(hz[:-1, :-1], z[:-1, :-1], rtol=0, atol=1e-12)
    np.testing.assert_allclose(hz, z, rtol=0, atol=1e-6 * np.ptp(z) + 1e-15)
    # bilinear between nodes: reference from the four corners
    x = rng.uniform(m.x[0], m.x[-1], 500)
    y = rng.uniform(m.y[0], m.y[-1], 500)
    i = np.minimum(((x - m.x[0]) / m.dx).astype(int), m.nx - 2)
    j = np.minimum(((y - m.y[0]) / m.dy).astype(int), m.ny - 2)
    tx = (x - m.x[i]) / m.dx
    ty = (y - m.y[j]) / m.dy
    ref = (z[j, i] * (1 - tx) * (1 - ty) + z[j, i + 1] * tx * (1 - ty)
           + z[j + 1, i] * (1 - tx) * ty + z[j + 1, i + 1] * tx * ty)
    np.testing.assert_allclose(soil.height(x, y), ref, rtol=0, atol=1e-6 * np.ptp(z) + 1e-15)
    # cell centres are the mean of the four corners
    xc = 0.5 * (m.x[:-1] + m.x[1:])
    yc = 0.5 * (m.y[:-1] + m.y[1:])
    XC, YC = np.meshgrid(xc, yc)
    mean4 = 0.25 * (z[:-1, :-1] + z[:-1, 1:] + z[1:, :-1] + z[1:, 1:])
    np.testing.assert_allclose(soil.height(XC, YC), mean4, rtol=0, atol=1e-12)


def test_height_2d_is_linear_along_x():
    soil = Carpet("dry_sand", extent=(-0.1, 0.1), cell=0.02, dims=2, width=0.1)
    soil.f_ext[2, 0, 3:6] = -2e4 * soil.model.cell_area
    for _ in range(5):
        soil.step(0.01)
    m = soil.model
    z = soil.surface()[0]
    np.testing.assert_allclose(soil.height(m.x[:-1]), z[:-1], atol=1e-12)
    xm = 0.5 * (m.x[:-1] + m.x[1:])
    np.testing.assert_allclose(soil.height(xm, 0.37), 0.5 * (z[:-1] + z[1:]), atol=1e-12)


def test_sinkage_and_plastic_deformation_after_unloading():
    """A uniform 20 kPa on a large patch: under load the centre sinks
    (p/k_φ)^(1/n) plastically plus p/k_vert elastically; unloading slowly
    springs back the elastic p/k_vert and leaves the plastic part. (A sudden
    release overshoots upward into the soil's small tensile strength and
    yields a little in tension, and a sudden load overshoots: the plastic
    branch is rate-independent, undamped.)"""
    p = presets.get("dry_sand")
    soil = Carpet(p, extent=(-0.3, 0.3, -0.3, 0.3), cell=0.02)
    m = soil.model
    xx, yy = np.meshgrid(m.x, m.y)
    patch = (np.abs(xx) < 0.2) & (np.abs(yy) < 0.2)
    far = (np.abs(xx) > 0.27) | (np.abs(yy) > 0.27)
    c = (m.ny // 2, m.nx // 2)
    pres = 20e3
    # load quasi-statically, over 2 s (a 0.2 s ramp overshoots: +2.7 % of
    # plastic sinkage, the plastic branch is undamped; 2 s: +0.3 %, 4 s: +0.2 %)
    for k in range(200):
        soil.f_ext[2][patch] = -pres * m.cell_area * (k + 1) / 200
        soil.step(0.01)
    for _ in range(20):
        soil.step(0.01)
    loaded = soil.sinkage()
    for k in range(20):                      # unload quasi-statically, over 0.2 s
        soil.f_ext[2][patch] = -pres * m.cell_area * (1 - (k + 1) / 20)
        soil.step(0.01)
    for _ in range(20):
        soil.step(0.01)
    after = soil.sinkage()
    plastic = soil.plastic_deformation()
    assert np.abs(soil.state.vel).max() < 1e-4                       # at rest again
    assert plastic[patch].min() > 1e-3
    assert np.abs(plastic[far]).max() < 0.01 * plastic[c]
    spring_back = loaded - after
    assert np.all(spring_back[patch] > 0)
    assert spring_back[c] == pytest.approx(pres / p.k_vert, rel=1e-6)   # elastic: exact (2e-15)
    assert spring_back[c] < 0.1 * loaded[c]                          # small: mostly plastic
    # (measured +0.30 %: the patch edge's k_c/b term, k_c/(0.2 m k_phi) = 0.3 %)
    assert plastic[c] == pytest.approx((pres / p.k_phi) ** (1 / p.n), rel=0.01)
    assert after[c] == pytest.approx(plastic[c], rel=1e-3)           # at rest on its plastic state


# --- shear: Mohr–Coulomb ----------------------------------------------------------------

def _uniform_shear(params, pressure, travel=0.1, speed=0.01):
    """Drag every surface mass of a small carpet uniformly along x through
    stiff springs (displacement control), under a uniform normal pressure.
    Uniform motion leaves the neighbour links unstrained, so the curve is
    the anchors' own. The kernel keeps each node within elastic reach of its
    anchor and books plastic flow in ``slip``: the material displacement is
    ``u_x + slip`` (slip is along +x here)."""
    soil = Carpet(params, extent=(-0.1, 0.1, -0.1, 0.1), cell=0.02)
    m, st, p = soil.model, soil.state, soil.model.params
    A = m.cell_area
    k_pull = 50 * p.k_horiz * A
    dt = 0.9 * m.stable_dt(50 * p.k_horiz)
    soil.f_ext[2] = -pressure * A
    for _ in range(int(0.3 / dt)):
        soil._substep(dt)
    mat = lambda: st.u[0, -1] + st.slip[-1]
    x0 = mat().copy()
    n = int(math.ceil(travel / speed / dt))
    js, xs, taus = [], [], []
    for s in range(1, n + 1):
        f = k_pull * (x0 + speed * dt * s - mat())
        soil.f_ext[0] = f
        soil._substep(dt)
        js.append(speed * dt * s)
        xs.append((mat() - x0).mean())
        taus.append(f.sum() / (A * m.nx * m.ny))
    sigma = pressure + p.areal_density * m.gravity
    return sigma, np.array(js), np.array(xs), np.array(taus), soil


@pytest.mark.parametrize("name", ["dry_sand", "clay"])
@pytest.mark.parametrize("pressure", [5e3, 20e3])
def test_anchor_shear_saturates_at_mohr_coulomb(name, pressure):
    """Without slip excavation (dig = 0), the tangential anchors carry
    c + σ tan φ once they yield, with σ including the layer's weight, and
    their elastic slope is k_horiz."""
    p = presets.get(name).replace(dig=0.0)
    sigma = pressure + p.areal_density * G
    tau_max = p.cohesion + sigma * p.tan_phi
    j_yield = tau_max / p.k_horiz
    sigma_run, j, x, tau, soil = _uniform_shear(p, pressure, travel=2.5 * j_yield + 0.02)
    assert sigma_run == pytest.approx(sigma)
    plateau = tau[j > 1.5 * j_yield + 0.01]
    assert plateau.mean() == pytest.approx(tau_max, rel=1e-4)      # measured <= 3e-5
    assert soil.state.slip.max() > 0.02                      # it did flow
    elastic = (tau > 0.3 * tau_max) & (tau < 0.8 * tau_max) & (j < 0.06)
    slope = np.polyfit(x[elastic], tau[elastic], 1)[0]
    assert slope == pytest.approx(p.k_horiz, rel=1e-6)             # measured <= 3e-9


@pytest.mark.parametrize("name", ["dry_sand", "clay"])
@pytest.mark.parametrize("pressure", [5e3, 20e3])
def test_shear_test_plateau_is_mohr_coulomb(name, pressure):
    p = presets.get(name)
    curve = plate.shear_test(name, pressure)        # 50 samples, each a 2 mm mean
    tau_max = p.cohesion + curve.sigma * p.tan_phi
    assert curve.sigma == pytest.approx(pressure + p.areal_density * G)
    plateau = curve.tau[curve.j > 0.07]
    assert plateau.mean() == pytest.approx(tau_max, rel=1e-3)      # measured <= 1.3e-4
    assert np.ptp(plateau) < 0.1 * tau_max
    # elastic part: slope k_horiz (in series with the 50x stiffer pull springs),
    # dragged quasi-statically (at 0.05 m/s clay's 4.5 mm elastic range passes
    # in two periods of its masses on their anchors: -4.6 %) and sampled
    # finely enough to resolve that range
    curve = plate.shear_test(name, pressure, travel=0.03, speed=0.005, samples=300)
    elastic = (curve.tau > 0.3 * tau_max) & (curve.tau < 0.8 * tau_max) \
        & (curve.j < tau_max / p.k_horiz)
    slope = np.polyfit(curve.j[elastic], curve.tau[elastic], 1)[0]
    assert slope == pytest.approx(p.k_horiz * 50 / 51, rel=1e-3)   # measured < 5e-5


@pytest.mark.parametrize("pressure", [5e3, 20e3])
def test_preset_shear_strength_is_sustained_while_digging(pressure):
    p = presets.get("dry_sand")
    sigma, j, x, tau, soil = _uniform_shear(p, pressure)
    tau_max = p.cohesion + sigma * p.tan_phi
    assert soil.state.E.max() > 0
    assert tau[j > 0.07].min() > 0.8 * tau_max


# --- plane strain: 2D chain vs 3D grid -----------------------------------------------

@pytest.mark.parametrize("name", [
    "dry_sand",
    pytest.param("lete_sand", marks=pytest.mark.xfail(strict=True, reason=(
        "3D edge-link yield is scaled by pi/4 for every link (mjsoil/carpet.py:202,217-218, "
        "`iso`), right for a disc's staircase edge but 21 % weak for a grid-aligned straight "
        "edge: the 3D strip loses 21 % of k_c/b and sits ~3.5 % below the 2D strip"))),
])
def test_plane_strain_strip_2d_equals_3d(name):
    c2 = plate.plate_test(name, 0.1, shape="strip", dims=2, cell=0.02)
    c3 = plate.plate_test(name, 0.1, shape="strip", dims=3, cell=0.02)
    np.testing.assert_allclose(c3.z, c2.z, rtol=0, atol=1e-4)
    sel = c2.z >= 0.005
    np.testing.assert_allclose(c3.p[sel], c2.p[sel], rtol=0.02)


@pytest.mark.parametrize("name", ["dry_sand", "lete_sand", "sandy_loam", "clay", "snow",
                                  "lunar", "mud"])
def test_3d_strip_plate_follows_bekker(name):
    """A strip plate 0.1 m wide across a 3D grid: its edges lie along the
    grid, as a wheel's sides do. Its pressure follows Bekker's
    (k_c/b + k_φ) zⁿ over 5-50 mm within the presets' 10 %. Measured, worst
    point: dry sand -3.9 %, LETE sand -6.0 %, sandy loam -3.1 %, clay
    -5.0 %, snow -8.9 %, lunar -4.5 %, mud -8.4 %: the uniform π/4 scaling
    of the edge links (see the strict xfail above) costs grid-aligned edges
    21 % of k_c/b; shared by direction (commit b7f0f59, reverted for now)
    they were -3.7, -2.6, -2.4, -1.7, -5.3, -4.1, -0.5 %."""
    bk = presets.bekker(name)
    c = plate.plate_test(name, 0.1, shape="strip", dims=3, cell=0.02)
    sel = (c.z >= 0.005) & (c.z <= 0.05)
    assert sel.sum() >= 30
    err = c.p[sel] / bk.pressure(c.z[sel], 0.1) - 1
    assert np.abs(err).max() < 0.10, f"{name}: error {err.min():+.3f}..{err.max():+.3f}"


# --- slopes ---------------------------------------------------------------------------

def _on_slope(angle, pressure=5e3, t_end=1.0):
    soil = Carpet("dry_sand", T.slope(angle), extent=(0.0, 0.18, 0.0, 0.18), cell=0.02)
    m = soil.model
    th = math.radians(angle)
    up = np.array([math.cos(th), 0.0, math.sin(th)])         # up the slope
    hist = []
    for k in range(int(round(t_end / 0.1))):
        if k == 0:
            # the pressure ramped in over the first 0.1 s: a load step on
            # plastic soil loads the shear link at once, before the normal
            # force (its Mohr-Coulomb cap) has built up as the anchor yields,
            # and slips it transiently (1.7 mm at 20 deg on dry sand)
            for r in range(1, 11):
                soil.f_ext[2] = -pressure * (r / 10) * m.cell_area
                soil.step(0.01)
        else:
            soil.step(0.1)
        along = np.tensordot(up, soil.state.u[:, -1], 1)
        hist.append((along.copy(), soil.state.slip[-1].copy()))
    return soil, hist


def test_slope_holds_where_the_soil_is_strong_enough():
    p = presets.get("dry_sand")
    angle, pres = 20.0, 5e3
    th = math.radians(angle)
    load = p.areal_density * G + pres                   # vertical load per area
    sigma = load * math.cos(th)
    assert math.tan(th) < p.tan_phi + p.cohesion / sigma     # infinite slope: stable
    soil, hist = _on_slope(angle, pres)
    along_02, along_1 = hist[1][0], hist[-1][0]
    assert np.abs(along_1 - along_02).max() < 1e-4      # no creep after the elastic response (3.7e-6)
    assert soil.state.slip.max() == 0.0
    assert np.abs(soil.state.vel).max() < 1e-6
    # the shear link carries the tangential load elastically: k_h t = (ρ t g + p) sin θ
    np.testing.assert_allclose(along_1, -load * math.sin(th) / p.k_horiz, rtol=1e-6)   # (3e-16)


def test_slope_creeps_beyond_the_infinite_slope_limit():
    p = presets.get("dry_sand")
    angle, pres = 40.0, 5e3
    th = math.radians(angle)
    sigma = (p.areal_density * G + pres) * math.cos(th)
    assert math.tan(th) > p.tan_phi + p.cohesion / sigma     # infinite slope: fails
    soil, hist = _on_slope(angle, pres)
    # the node stays within elastic reach of its anchor; the material flows
    # past it (slip, along the slope, downhill)
    slip_05, slip_1 = hist[4][1], hist[-1][1]
    assert slip_1.min() > 5e-3
    assert np.all(slip_1 > slip_05 + 5e-3)               # still flowing
    # at the start of each substep the mass sits on the yield surface; within
    # the substep it moves on with the flowing material (h |v|)
    h = 0.1 / soil.substeps_for(0.1)
    flow = h * np.linalg.norm(soil.state.vel[:, -1], axis=0).max()
    assert np.abs(hist[-1][0]).max() < (p.cohesion + sigma * p.tan_phi) / p.k_horiz + flow + 1e-3


# --- bad input ---------------------------------------------------------------------------

@pytest.mark.parametrize("field", ["bulk_density", "layer_thickness", "k_vert", "k_phi",
                                   "k_horiz", "janosi_k"])
@pytest.mark.parametrize("value", [float("nan"), float("inf"), -1.0, 0.0])
def test_soil_params_positive_fields(field, value):
    with pytest.raises(ValueError, match=field):
        SoilParams(**{field: value})


@pytest.mark.parametrize("field", ["k_c", "g_shear", "tension", "cohesion", "k_plane", "dig",
                                   "contact_friction", "zeta_vert", "zeta_horiz", "zeta_link"])
@pytest.mark.parametrize("value", [float("nan"), float("-inf"), -1.0])
def test_soil_params_nonnegative_fields(field, value):
    with pytest.raises(ValueError, match=field):
        SoilParams(**{field: value})


@pytest.mark.parametrize("kw, name", [
    (dict(hardening="linear"), "hardening"),
    (dict(n=0.0), "n"),
    (dict(friction_angle=90.0), "friction_angle"),
    (dict(friction_angle=-1.0), "friction_angle"),
    (dict(hardening="exponential", p0=0.0), "p0"),
    (dict(hardening="exponential", s0=-0.01), "s0"),
    (dict(k_c=100.0, g_shear=0.0), "g_shear"),
])
def test_soil_params_other_bad_fields(kw, name):
    with pytest.raises(ValueError, match=name):
        SoilParams(**kw)


@pytest.mark.parametrize("kw, match", [
    (dict(cell=0.0), "cell"),
    (dict(cell=-0.02), "cell"),
    (dict(cell=float("nan")), "cell"),
    (dict(dims=1), "dims"),
    (dict(dims=4), "dims"),
    (dict(layers=0), "layers"),
    (dict(layers=2.5), "layers"),
    (dict(extent=(0.1, -0.1, -0.1, 0.1)), "extent"),
    (dict(extent=(-0.1, 0.1, 0.1, -0.1)), "extent"),
    (dict(extent=(0.1, 0.1, -0.1, 0.1)), "extent"),
    (dict(extent=(0.1, -0.1), dims=2), "extent"),
    (dict(extent=(-0.1, float("nan"), -0.1, 0.1)), "extent"),
    (dict(extent=(-0.1, 0.1)), "extent"),          # 3D needs four numbers
    (dict(gravity=0.0), "gravity"),
    (dict(width=0.0, dims=2, extent=(-0.1, 0.1)), "width"),
])
def test_carpet_bad_grid_arguments(kw, match):
    args = dict(extent=(-0.1, 0.1, -0.1, 0.1), cell=0.02)
    args.update(kw)
    with pytest.raises(ValueError, match=match):
        Carpet("dry_sand", **args)


@pytest.mark.parametrize("kw", [dict(), dict(layers=3, dtype=np.float32),
                                dict(dims=2, extent=(0.0, 1.0)),
                                dict(extent=(0.0, 0.5, 0.0, 0.3), cell=0.01, layers=2)])
def test_carpet_bytes_counts_every_array(kw, owned_bytes):
    """The memory check's count is the memory a carpet really owns: every
    array of its model, state, pristine copy, forces and buffers."""
    c = Carpet("dry_sand", **kw)
    m = c.model
    assert owned_bytes(c) == carpet_bytes(m.nl, m.ny, m.nx, c.dtype)


def _fits_message(err):
    """The numbers a grid-too-big message gives: (ny, nx, layers, masses,
    GiB needed, GiB allowed, the smallest cell, the largest extent's side)."""
    msg = str(err)
    g = re.search(r"is (\d+) x (\d+) x (\d+) layer\(s\) = ([\d.e+]+) soil masses, needing "
                  r"([\d.e+]+) GiB .* allowed ([\d.e+]+) GiB .* physical memory\)\. What fits: "
                  r"cell >= ([\d.e+-]+) m .* at most ([\d.e+-]+) m", msg)
    assert g, msg
    return [float(x) for x in g.groups()]


def test_grid_too_big_is_refused_before_allocating(monkeypatch):
    """On a machine of 256 MiB (mocked) a 2 m x 2 m carpet at 2 mm (1e6
    masses, 0.4 GiB) is refused, fast, with its size, the memory it needs and
    the memory allowed; the cell and the extent the message says fit do fit,
    and a normal grid is unaffected."""
    from mjsoil.soil import carpet as C
    monkeypatch.setattr(C, "physical_memory", lambda: 256 * 2 ** 20)
    ext = (-1.0, 1.0, -1.0, 1.0)
    with pytest.raises(ValueError, match="too big for this machine") as e:
        Carpet("dry_sand", extent=ext, cell=0.002)
    ny, nx, nl, n, need, allowed, cell_ok, side_ok = _fits_message(e.value)
    assert (ny, nx, nl) == (1001, 1001, 1) and n == pytest.approx(ny * nx, rel=1e-3)
    assert need == pytest.approx(carpet_bytes(1, 1001, 1001) / 2 ** 30, rel=1e-3)
    assert allowed == pytest.approx(C.MEMORY_FRACTION * 0.25, rel=1e-3)
    assert C.check_grid_size(ext, cell_ok)                        # fits
    assert C.check_grid_size((0.0, side_ok, 0.0, side_ok), 0.002)
    with pytest.raises(ValueError):                               # and is the limit, to 3 digits
        C.check_grid_size(ext, cell_ok * 0.99)
    with pytest.raises(ValueError):
        C.check_grid_size((0.0, side_ok * 1.01, 0.0, side_ok * 1.01), 0.002)
    assert Carpet("dry_sand", extent=ext, cell=0.02).model.nx == 101
    with pytest.raises(ValueError, match="cell"):
        Carpet("dry_sand", cell=1e-320)                           # overflows the count


def test_carpet_bad_params_and_names():
    with pytest.raises(ValueError, match="dry_sand"):
        Carpet("not_a_soil")
    with pytest.raises(ValueError, match="SoilParams"):
        Carpet(3.0)
    with pytest.raises(ValueError, match="terrain"):
        Carpet("dry_sand", "no_such_terrain")


def test_heightmap_with_nan_is_a_value_error():
    data = np.zeros((6, 6))
    data[2, 4] = np.nan
    with pytest.raises(ValueError, match="finite"):
        Carpet("dry_sand", T.heightmap(data, (-0.1, 0.1, -0.1, 0.1)),
               extent=(-0.1, 0.1, -0.1, 0.1), cell=0.02)
    with pytest.raises(ValueError, match="depth"):
        Carpet("dry_sand", T.flat().with_depth(lambda x, y: np.where(x > 0, np.nan, 0.1)),
               extent=(-0.1, 0.1, -0.1, 0.1), cell=0.02)


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_terrain_with_non_finite_surface_is_a_value_error(bad):
    terr = T.Terrain("broken", lambda x, y: np.where(x > 0.05, bad, 0.0))
    with pytest.raises(ValueError, match="finite"):
        Carpet("dry_sand", terr, extent=(-0.1, 0.1, -0.1, 0.1), cell=0.02)


def test_mark_nonzero_marks_exactly_the_unmarked_tiles_holding_state():
    """``Carpet.mark_nonzero`` (the passive-soil check's look for soil
    written by hand) against a tile-by-tile numpy reference: on a 70 x 45
    grid in 16-node tiles (the last ones cut), a few state values set in
    different fields, tiles and rows, a -0.0 (equal to 0: no state), and a
    value in a tile already marked: exactly the unmarked tiles holding a
    value other than 0 become MARK_NEW, the marked ones keep their mark."""
    from mjsoil.soil.carpet import MARK_NEW, MARK_SUMMED, UNMARKED
    car = Carpet("dry_sand", extent=(0.0, 0.88, 0.0, 1.38), cell=0.02)
    st = car.state
    ny, nx = st.S.shape[1:]
    assert (ny, nx) == (70, 45)
    t = 16
    st.vel[2, -1, 3, 44] = 1e-9           # the last column, in a tile cut to 13
    st.S[-1, 69, 0] = 2e-3                # the last row, in a tile cut to 6
    st.hx[-1, 20, 17] = -4e-7
    st.u[0, -1, 33, 30] = -0.0            # equal to 0: no state
    st.slip[-1, 5, 5] = 1.0               # in a tile marked already
    marks = np.full((-(-ny // t), -(-nx // t)), UNMARKED, np.uint8)
    marks[0, 0] = MARK_SUMMED
    expect = marks.copy()
    for a in range(marks.shape[0]):
        for b in range(marks.shape[1]):
            if marks[a, b] != UNMARKED:
                continue
            box = (slice(a * t, a * t + t), slice(b * t, b * t + t))
            if any((getattr(st, f)[(..., *box)] != 0.0).any() for f in st.FIELDS):
                expect[a, b] = MARK_NEW
    assert (expect == MARK_NEW).sum() == 3
    car.mark_nonzero(marks, t)
    np.testing.assert_array_equal(marks, expect)
