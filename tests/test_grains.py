"""Particle agglomerates (paper §4): kernels against plain NumPy references,
neighbour search against brute force, conservation laws, determinism, the
two stable distances of Fig. 3, and bad input."""
import numpy as np
import pytest

from mjsoil.grains import Agglomerate, GrainParams, presets
from mjsoil.grains import _kernel as K
from mjsoil.grains.presets import get
from mjsoil.soil.carpet import SoilDivergenceError

RNG = np.random.default_rng(13)


# --- NumPy references ------------------------------------------------------------

def _profile_ref(dist, force, d):
    """Piecewise-linear profile: np.interp inside, the first segment's slope
    below the first breakpoint, zero from the breaking threshold on."""
    slope = (force[1] - force[0]) / (dist[1] - dist[0])
    f = np.interp(d, dist, force)
    f = np.where(d < dist[0], force[0] + slope * (d - dist[0]), f)
    return np.where(d >= dist[-1], 0.0, f)


def _pair_forces_ref(ag, pos, vel, hist, h):
    """All pairs by brute force, the laws written out in NumPy; ``hist`` maps
    a pair (i, j) to its tangential stretch, updated in place."""
    n, dim = pos.shape
    out = np.zeros((n, dim))
    i, j = np.triu_indices(n, 1)
    q = ag.ptab[ag.typ[i], ag.typ[j]]
    dvec = pos[j] - pos[i]
    dist = np.linalg.norm(dvec, axis=1)
    reach = ag.prof_d[q, -1]
    keep = dist < reach
    i, j, q, dvec, dist = i[keep], j[keep], q[keep], dvec[keep], dist[keep]
    inside = set(zip(i.tolist(), j.tolist()))
    for key in hist:                             # out of reach: the contact let go
        if key not in inside:
            hist[key] = np.zeros(dim)
    nv = dvec / dist[:, None]
    dv = vel[j] - vel[i]
    ddot = (dv * nv).sum(1)
    f = np.empty(len(i))
    col = ag.law[q] == 0
    f[col] = np.maximum(0.0, ag.kcol[q[col]] * (ag.prof_d[q[col], -1] - dist[col])
                        - ag.zn[q[col]] * ddot[col])
    for m in np.flatnonzero(~col):
        f[m] = _profile_ref(ag.prof_d[q[m]], ag.prof_f[q[m]], dist[m]) - ag.zn[q[m]] * ddot[m]
    vt = dv - ddot[:, None] * nv
    vtn = np.linalg.norm(vt, axis=1)
    ft = np.minimum(ag.gt[q] * vtn, ag.mu[q] * np.maximum(f, 0.0))
    ft = np.where(f > 0.0, ft, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        tdir = np.where(vtn[:, None] > 0, vt / vtn[:, None], 0.0)
    tang = ft[:, None] * tdir
    for m in np.flatnonzero(ag.kt[q] > 0):      # the elasto-plastic tangential spring
        key = (int(i[m]), int(j[m]))
        if f[m] <= 0.0:
            hist[key] = np.zeros(dim)
            tang[m] = 0.0
            continue
        xi = hist.get(key, np.zeros(dim))
        xi = xi - (xi @ nv[m]) * nv[m] + h * vt[m]
        t = ag.kt[q[m]] * xi + ag.gt[q[m]] * vt[m]
        cap = ag.mu[q[m]] * f[m]
        if np.linalg.norm(t) > cap:
            t = t * cap / np.linalg.norm(t)
            xi = (t - ag.gt[q[m]] * vt[m]) / ag.kt[q[m]]
        hist[key] = xi
        tang[m] = t
    fi = -f[:, None] * nv + tang
    np.add.at(out, i, fi)
    np.add.at(out, j, -fi)
    return out


def _jumbled(preset, dims, n_side=7, seed=1):
    """A loose random cloud of grains of a preset, pairs at all distances."""
    kinds, fr = get(preset)
    r = max(k.radius for k in kinds)
    rng = np.random.default_rng(seed)
    pts = []
    while len(pts) < n_side ** 2:
        p = rng.uniform(0.0, n_side * 2.2 * r, dims)
        if all(np.linalg.norm(p - q) > 1.6 * r for q in pts):
            pts.append(p)
    pos = np.array(pts) + 0.05
    typ = rng.choice(len(kinds), len(pos), p=np.array(fr) / sum(fr))
    ag = Agglomerate(kinds, pos, np.zeros(dims), np.full(dims, 0.2), typ=typ, gravity=0.0)
    vel = rng.normal(0.0, 0.05, pos.shape)
    return ag, pos, vel


@pytest.mark.parametrize("dims", [2, 3])
@pytest.mark.parametrize("preset", ["sand", "agglomerate_2b", "agglomerate_2c", "agglomerate_3"])
def test_pair_forces_match_numpy_reference(preset, dims):
    ag, pos, vel = _jumbled(preset, dims)
    ag.rebuild_pairs(pos)
    n_p = ag._npairs
    # stretched springs (some past the cap), and a big step, so that both the
    # stick and the slip branches run
    hist = RNG.normal(0.0, 2e-4, (len(ag._pairs), dims))
    h = 1e-3
    ref_hist = {tuple(p): hist[m].copy() for m, p in enumerate(ag._pairs[:n_p].tolist())}
    got = np.zeros_like(pos)
    K.pair_forces(pos, vel, ag.typ, ag._pairs, n_p, ag.ptab, ag.law, ag.prof_d, ag.prof_f,
                  ag.kcol, ag.zn, ag.mu, ag.gt, ag.kt, hist, h, got, np.zeros(3), np.zeros(3),
                  np.zeros(3))
    ref = _pair_forces_ref(ag, pos, vel, ref_hist, h)
    scale = np.abs(ref).max()
    assert scale > 0.0
    np.testing.assert_allclose(got, ref, rtol=1e-10, atol=1e-12 * scale)
    if ag.kt.max() > 0:
        for m, p in enumerate(ag._pairs[:n_p].tolist()):
            if tuple(p) in ref_hist:
                np.testing.assert_allclose(hist[m], ref_hist[tuple(p)], rtol=1e-10, atol=1e-15)


def test_history_survives_neighbour_list_rebuilds():
    ag, pos, vel = _jumbled("sand", 2)
    old = ag.pairs
    ag._hist[:ag._npairs] = RNG.normal(0.0, 1e-5, (ag._npairs, 2))
    by_pair = {tuple(p): ag._hist[m].copy() for m, p in enumerate(old.tolist())}
    ag.pos[:] += RNG.normal(0.0, 0.2 * ag.rad.min(), ag.pos.shape)    # pairs come and go
    ag.rebuild()
    kept = 0
    for m, p in enumerate(ag.pairs.tolist()):
        want = by_pair.get(tuple(p), np.zeros(2))
        kept += tuple(p) in by_pair
        np.testing.assert_array_equal(ag._hist[m], want)
    assert 0 < kept < ag._npairs or kept < len(old)


def test_laws_are_the_papers_profiles():
    """Fig. 2a: one well for every pair; Fig. 2c: two thresholds S < S' and two
    sizes, the joint the weaker law; Fig. 3: two stable distances, the inner
    well deeper (compressed grains more cohesive)."""
    ag, *_ = _jumbled("agglomerate_2b", 2)
    d, f = ag.prof_d[0], ag.prof_f[0]
    assert ag.law[0] == 1 and f.min() < 0.0 and np.sum(np.diff(np.sign(f[f != 0])) != 0) == 1
    ag, *_ = _jumbled("agglomerate_2c", 2)
    (a, b) = ag.kinds
    assert a.radius < b.radius and a.break_gap < b.break_gap
    r0 = ag.prof_d[:, 1]
    gap = ag.prof_d[:, -1] - r0
    np.testing.assert_allclose(r0, [2 * a.radius, a.radius + b.radius,
                                    a.radius + b.radius, 2 * b.radius])
    np.testing.assert_allclose(gap, [a.break_gap, a.break_gap, a.break_gap, b.break_gap])
    ag, *_ = _jumbled("agglomerate_3", 2)
    d, f = ag.prof_d[0], ag.prof_f[0]
    zeros = d[1:-1][np.isclose(f[1:-1], 0.0) & (np.diff(f)[1:] < 0)]
    assert len(zeros) == 2                       # two stable rest distances
    wells = f[f < 0]
    assert wells[0] < wells[1] < 0.0             # the compact well deeper


@pytest.mark.parametrize("dims", [2, 3])
@pytest.mark.parametrize("preset", ["agglomerate_2b", "agglomerate_3"])
def test_one_law_kernel_equals_general_kernel(preset, dims):
    """The vectorised one-law kernel (blocks of 64 pairs, branches as selects,
    1/dist and the profile's slopes instead of three and one divisions) gives
    the general kernel's forces to round-off, on a cloud with pairs at all
    distances (in the hard core, in the wells, out of reach: exactly zero
    there) and a pair count that is not a multiple of the block; and the NumPy
    reference's."""
    ag, pos, vel = _jumbled(preset, dims, n_side=9)
    assert len(ag.kinds) == 1 and ag.kt[0] == 0.0
    ag.rebuild_pairs(pos)
    n_p = ag._npairs
    assert n_p % K.BLOCK != 0
    d = np.linalg.norm(pos[ag._pairs[:n_p, 1]] - pos[ag._pairs[:n_p, 0]], axis=1)
    assert (d < ag.prof_d[0, 1]).any() and (d >= ag.reach).any()
    general = np.zeros_like(pos)
    K.pair_forces(pos, vel, ag.typ, ag._pairs, n_p, ag.ptab, ag.law, ag.prof_d, ag.prof_f,
                  ag.kcol, ag.zn, ag.mu, ag.gt, ag.kt, np.zeros((len(ag._pairs), dims)), 1e-4,
                  general, np.zeros(3), np.zeros(3), np.zeros(3))
    one = np.zeros_like(pos)
    K.pair_forces_one_law(pos, vel, ag._pairs, n_p, ag.law, ag.prof_d, ag.prof_f, ag.kcol,
                          ag.zn, ag.mu, ag.gt, np.zeros(K.BLOCK_SCRATCH), one)
    scale = np.abs(general).max()
    np.testing.assert_allclose(one, general, rtol=1e-13, atol=1e-14 * scale)
    # a grain whose every pair is out of reach gets exactly nothing
    lonely = np.setdiff1d(np.arange(len(pos)), ag._pairs[:n_p][d < ag.reach].ravel())
    assert np.all(one[lonely] == 0.0)
    ref = _pair_forces_ref(ag, pos, vel, {}, 1e-4)
    np.testing.assert_allclose(one, ref, rtol=1e-10, atol=1e-12 * np.abs(ref).max())


@pytest.mark.parametrize("dims", [2, 3])
@pytest.mark.parametrize("preset", ["agglomerate_2b", "agglomerate_3"])
def test_one_law_step_equals_general_step(preset, dims):
    """A whole step through the one-law pass (specialised per dimension and
    profile length) and through the general one (taken when the profile has
    one breakpoint more, the threshold repeated: the same law) agree to
    round-off over 20 ms of a pour: pair forces, walls, update and rebuilds
    (the grains fall about 2 mm; measured differences 1e-17 m, 3e-14 m/s)."""
    kinds, fr = get(preset)
    ext = (0.0, 0.05) if dims == 2 else (0.0, 0.03, 0.0, 0.03)
    ags = [Agglomerate.bed(kinds, fractions=fr, dims=dims, extent=ext, depth=0.02, seed=1,
                           lattice="cubic", spacing=1.15, jitter=0.45) for _ in range(2)]
    general = ags[1]
    general.prof_d = np.concatenate([general.prof_d, general.prof_d[:, -1:]], axis=1)
    general.prof_f = np.concatenate([general.prof_f, general.prof_f[:, -1:]], axis=1)
    start = ags[0].pos.copy()
    for _ in range(20):
        for ag in ags:
            ag.step(1e-3)
    assert np.abs(ags[0].pos - start).max() > 1e-3          # the bed moved
    np.testing.assert_allclose(ags[0].pos, general.pos, rtol=0.0, atol=1e-14)
    np.testing.assert_allclose(ags[0].vel, general.vel, rtol=0.0, atol=1e-11)
    np.testing.assert_allclose(ags[0].wall_force, general.wall_force, rtol=1e-10)


@pytest.mark.parametrize("dtype", [np.int64, K.PAIR_DTYPE])
@pytest.mark.parametrize("dims", [2, 3])
def test_cell_list_equals_brute_force(dims, dtype):
    """Also in the agglomerate's own index type (unsigned 32-bit)."""
    n = 400
    pos = RNG.uniform(-0.01, 0.11, (n, dims))     # some grains outside the box
    lo, hi = np.zeros(dims), np.full(dims, 0.1)
    cutoff = 0.013
    head = np.zeros(10 ** dims, np.int64)
    pairs = np.zeros((8 * n, 2), dtype)
    cnt = K.cell_pairs(pos, cutoff, lo, hi, head, np.zeros(n, np.int64), pairs)
    assert cnt <= len(pairs)
    i, j = np.triu_indices(n, 1)
    near = np.linalg.norm(pos[j] - pos[i], axis=1) < cutoff
    ref = set(zip(i[near].tolist(), j[near].tolist()))
    got = set(map(tuple, pairs[:cnt].tolist()))
    assert got == ref and cnt == len(ref) > 0
    # too small a buffer: the count says how many are needed, nothing is lost
    small = np.zeros((3, 2), dtype)
    assert K.cell_pairs(pos, cutoff, lo, hi, head, np.zeros(n, np.int64), small) == cnt


def test_wall_forces_reference():
    g = GrainParams.from_material(0.002, 2650.0, 0.0, 32.0)      # history-free friction
    kinds = (g,)
    pos = np.array([[0.5 * g.radius, 0.05], [0.05, 0.3 * g.radius], [0.05, 0.05]])
    vel = np.array([[-0.01, 0.02], [0.03, -0.02], [1.0, 1.0]])
    ag = Agglomerate(kinds, pos, [0.0, 0.0], [0.1, 0.1], gravity=0.0)
    f = np.zeros_like(pos)
    react = np.zeros(2)
    K.wall_forces(pos, vel, ag.rad, ag.typ, ag.lo, ag.hi, ag.kw, ag.zw, ag.muw, ag.gtw, ag.ktw,
                  ag._whist, 1e-4, f, react, np.arange(len(pos)), len(pos))
    # grain 0 on the left wall: normal along +x, friction against its z sliding
    fn0 = max(0.0, g.stiffness * (g.radius - pos[0, 0]) - g.damping * vel[0, 0])
    ft0 = min(g.tangential_damping * abs(vel[0, 1]), g.friction * fn0)
    fn1 = max(0.0, g.stiffness * (g.radius - pos[1, 1]) - g.damping * vel[1, 1])
    ft1 = min(g.tangential_damping * abs(vel[1, 0]), g.friction * fn1)
    ref = np.array([[fn0, -np.sign(vel[0, 1]) * ft0], [-np.sign(vel[1, 0]) * ft1, fn1], [0, 0]])
    np.testing.assert_allclose(f, ref, rtol=1e-12)
    np.testing.assert_allclose(react, -ref.sum(0), rtol=1e-12)


# --- conservation, stability and determinism -------------------------------------

@pytest.mark.parametrize("preset", ["agglomerate_2c", "agglomerate_3"])
def test_momentum_kept_to_round_off(preset):
    """No gravity, no wall reached: pair forces (cohesion, damping, friction)
    are exactly opposite, so the total momentum stays what it was."""
    ag, pos, vel = _jumbled(preset, 3)
    ag.vel[:] = vel
    p0 = ag.momentum()
    scale = float((ag.mass[:, None] * np.abs(vel)).sum())
    ag.step(0.02)
    assert ag.kinetic_energy() < 0.5 * float((ag.mass[:, None] * vel ** 2).sum())  # damped
    np.testing.assert_allclose(ag.momentum(), p0, atol=1e-13 * scale)


def _elastic_energy(ag):
    """Kinetic plus the springs' energy 1/2 k overlap^2 (pairs and walls)."""
    e = ag.kinetic_energy()
    i, j = np.triu_indices(ag.n, 1)
    d = np.linalg.norm(ag.pos[j] - ag.pos[i], axis=1)
    rc = ag.rad[i] + ag.rad[j]
    e += 0.5 * ag.kw[0] * float((np.maximum(rc - d, 0.0) ** 2).sum())
    gaps = np.concatenate([ag.pos - ag.lo, (ag.hi - ag.pos)[:, :-1]], axis=1)
    e += 0.5 * ag.kw[0] * float((np.maximum(ag.rad[:, None] - gaps, 0.0) ** 2).sum())
    return e


def test_energy_bounded_for_undamped_elastic_collisions():
    """Symplectic Euler on undamped collisions: the energy wanders only while
    grains overlap and returns after (no drift), and the wander shrinks at
    least in proportion to the step (first order)."""
    g = GrainParams(radius=0.002, density=2650.0, stiffness=600.0)    # no damping
    rng = np.random.default_rng(3)
    x, z = np.meshgrid(np.arange(8), np.arange(8))
    pos = 0.006 + 0.0055 * np.c_[x.ravel(), z.ravel()] + rng.uniform(-5e-4, 5e-4, (64, 2))
    vel = rng.normal(0.0, 0.3, pos.shape)
    wander = []
    for refine in (1, 8):
        ag = Agglomerate(g, pos, [0.0, 0.0], [0.05, 0.05], vel=vel, gravity=0.0)
        sub = refine * int(np.ceil(1e-3 / (0.9 * ag.dt_stable)))
        e0 = _elastic_energy(ag)
        es = []
        for _ in range(200):
            ag.step(1e-3, substeps=sub)
            es.append(_elastic_energy(ag))
        es = np.array(es) / e0 - 1.0
        wander.append(np.abs(es).max())
        assert abs(es[-50:].mean() - es[:50].mean()) < 0.25 * wander[-1]       # no drift
        # the grains did exchange momentum: velocities have been redistributed
        assert not np.allclose(np.sort(np.abs(ag.vel.ravel())), np.sort(np.abs(vel.ravel())))
    assert wander[1] < wander[0] / 4.0


def test_settled_bed_rests_on_the_floor_and_is_deterministic():
    kinds, fr = get("agglomerate_2c")
    runs = []
    for _ in range(2):
        ag = Agglomerate.bed(kinds, fractions=fr, dims=2, extent=(0.0, 0.06), depth=0.02, seed=4)
        # 0.3 s: the mixed preset's contacts are 5x softer than the others' (it rings
        # sqrt(5) x longer); measured floor/weight 1.0068 at 0.15 s, 1.00004 at 0.3 s
        ag.settle(0.3)
        runs.append(ag)
    a, b = runs
    assert a.pos.tobytes() == b.pos.tobytes() and a.vel.tobytes() == b.vel.tobytes()
    # at rest the floor carries the whole weight (Newton's third law with the walls)
    weight = a.mass.sum() * a.gravity
    assert a.wall_force[-1] == pytest.approx(-weight, rel=1e-3)
    top = a.height(np.linspace(0.01, 0.05, 9))
    assert np.all(top > 0.5 * 0.02) and np.all(top < 0.02 + 2 * max(k.radius for k in kinds))


def test_two_minimum_profile_has_two_stable_distances():
    """Fig. 3: a pair left at the compact distance stays compact, a pair left
    at contact stays loose — two virtual bulks."""
    kinds, _ = get("agglomerate_3")
    g = kinds[0]
    r0 = 2 * g.radius
    for start, rest in ((r0, r0), (r0 - g.compact_gap, r0 - g.compact_gap)):
        pos = np.array([[0.05, 0.05], [0.05 + start * 1.005, 0.05]])
        ag = Agglomerate(kinds, pos, [0.0, 0.0], [0.1, 0.1], gravity=0.0)
        ag.step(0.05)
        assert np.linalg.norm(ag.pos[1] - ag.pos[0]) == pytest.approx(rest, abs=0.02 * g.compact_gap)


# --- bad input -------------------------------------------------------------------

def test_bad_input_is_a_clear_error():
    with pytest.raises(ValueError, match="radius = -1"):
        GrainParams(radius=-1, density=2650, stiffness=1.0)
    with pytest.raises(ValueError, match="break_gap"):
        GrainParams(radius=0.002, density=2650, stiffness=100.0, law="one_minimum",
                    cohesion_force=1.0, break_gap=0.001)
    with pytest.raises(ValueError, match="unknown law"):
        GrainParams(radius=0.002, density=2650, stiffness=1.0, law="glue")
    with pytest.raises(ValueError, match="friction_angle = 95"):
        GrainParams.from_material(0.002, 2650, 0.0, 95)
    kinds, _ = get("sand")
    with pytest.raises(ValueError, match="overlap"):
        Agglomerate(kinds, [[0.05, 0.05], [0.0505, 0.05]], [0, 0], [0.1, 0.1])
    with pytest.raises(ValueError, match="outside the box"):
        Agglomerate(kinds, [[0.05, -0.01]], [0, 0], [0.1, 0.1])
    ag = Agglomerate(kinds, [[0.05, 0.05]], [0, 0], [0.1, 0.1])
    with pytest.raises(ValueError, match="stability bound"):
        ag.step(1e-2, substeps=1)
    with pytest.raises(ValueError, match="unknown grain preset"):
        get("mud")
    assert {"sand", "agglomerate_2b", "agglomerate_2c", "agglomerate_3"} <= set(presets.names())


def test_divergence_names_the_grain():
    kinds, _ = get("sand")
    ag = Agglomerate(kinds, [[0.05, 0.05], [0.06, 0.05]], [0, 0], [0.1, 0.1])
    ag.f_ext[1] = [0.0, 1e4]
    with pytest.raises(SoilDivergenceError, match=r"grain 1 .* moves at"):
        ag.step(1e-2)


def _flank_angle(ag):
    """Slope [deg] of a half heap leaning on the left wall, fitted between 20 %
    and 80 % of its height."""
    xs = np.linspace(0.0, ag.hi[0], 1001)
    h = ag.height(xs)
    h0 = h[(xs > 0.005) & (xs < 0.01)].max()
    sel = (h > 0.2 * h0) & (h < 0.8 * h0) & (xs > 0.01)
    return np.degrees(np.arctan(-np.polyfit(xs[sel], h[sel], 1)[0]))


def test_stiction_holds_a_sand_slope_and_the_viscous_law_creeps():
    """A settled column of bidisperse sand (2 and 2.4 mm, 32 deg) released
    against a wall slumps to a half heap. With the tangential spring the
    heap stops and keeps its slope; with the history-free law it creeps flatter
    and flatter."""
    angles = {}
    for stick in (2.0 / 7.0, 0.0):
        kinds = tuple(GrainParams.from_material(r, 2650.0, 0.0, 32.0, stick_ratio=stick)
                      for r in (0.002, 0.0024))
        col = Agglomerate.bed(kinds, dims=2, extent=(0.0, 0.04), depth=0.08,
                              fractions=(0.5, 0.5), seed=0)
        col.settle(0.3, 2e-3)
        ag = Agglomerate(kinds, col.pos, [0.0, 0.0], [0.3, col.hi[1]], typ=col.typ)
        a = []
        for _ in range(3):
            ag.step(0.4)
            a.append(_flank_angle(ag))
        angles[stick] = a
    held, creep = angles[2.0 / 7.0], angles[0.0]
    assert abs(held[2] - held[1]) < 0.5 and held[2] > 30.0
    assert creep[0] > creep[1] > creep[2] and creep[2] < held[2] - 15.0
