"""Soil presets against their terramechanics targets (DESIGN §2.6).

Simulated bevameter plates follow Bekker's ``p = (k_c/b + k_φ) zⁿ`` for two
plate sizes, in 2D (strip) and 3D (disc); the two-plate fit recovers the
Bekker numbers; the answer does not depend on the cell size; and a rigid
wheel sinks as Bekker's wheel formula says.
"""
import functools
import math

import numpy as np
import pytest

from mjsoil.soil import calibration, plate, presets
from mjsoil.soil.carpet import Carpet

BEKKER_PRESETS = [n for n in presets.names() if presets.bekker(n) is not None]
WIDTHS = (0.1, 0.2)
CELL = {0.1: 0.01, 0.2: 0.02}          # a plate spans 10-20 cells
Z_LO, Z_HI = 0.005, 0.05               # sinkage range of the check [m]


def curve(name, b, shape, cell=None):
    """Plate curve (disc: 3D, radius b; strip: 2D, width b), computed once."""
    return _curve(name, b, shape, cell or CELL[b])


@functools.lru_cache(maxsize=None)
def _curve(name, b, shape, cell):
    dims = 3 if shape == "disc" else 2
    return plate.plate_test(name, b, shape=shape, dims=dims, cell=cell, speed=0.01, z_max=Z_HI)


def in_range(c):
    sel = (c.z >= Z_LO) & (c.z <= Z_HI)
    assert sel.sum() >= 30
    return c.z[sel], c.p[sel]


# --- registry ---------------------------------------------------------------------

def test_names_and_aliases():
    names = presets.names()
    for n in ("dry_sand", "lete_sand", "sandy_loam", "clay", "snow", "lunar", "mud",
              "pulverulent", "rigid"):
        assert n in names
    assert presets.get("sandy") is presets.get("dry_sand")
    assert presets.get("muddy") is presets.get("mud")
    assert presets.bekker("sandy") is presets.bekker("dry_sand")
    assert presets.bekker("pulverulent") is None
    for n in names:
        p = presets.get(n)
        assert p.name == n
        assert presets.get(p) is p


def test_unknown_preset_lists_valid_names():
    with pytest.raises(ValueError) as info:
        presets.get("nope")
    msg = str(info.value)
    assert "nope" in msg
    for n in presets.names():
        assert n in msg
    assert "sandy" in msg and "muddy" in msg


def test_presets_carry_their_mohr_coulomb_numbers():
    for n in BEKKER_PRESETS:
        bk, p = presets.bekker(n), presets.get(n)
        assert p.cohesion == bk.cohesion and p.friction_angle == bk.friction_angle
        assert p.bulk_density == bk.density
        # Bekker's z is the whole sinkage: the anchors' plastic law is Bekker's
        # curve less the elastic give of anchor and contact (calibration.plastic_law)
        k_phi, n_pl = calibration.plastic_law(bk, p.k_vert)
        assert (p.k_phi, p.n) == (k_phi, n_pl)
        assert p.k_c == pytest.approx(bk.k_c * k_phi / bk.k_phi, rel=1e-12)


# --- plate sinkage: Bekker ------------------------------------------------------------

@pytest.mark.parametrize("b", WIDTHS)
@pytest.mark.parametrize("shape", ["strip", "disc"])
@pytest.mark.parametrize("name", BEKKER_PRESETS)
def test_plate_follows_bekker(name, shape, b):
    bk = presets.bekker(name)
    z, p = in_range(curve(name, b, shape))
    assert np.all(np.diff(p) > 0)
    err = p / bk.pressure(z, b) - 1
    assert np.abs(err).max() < 0.10, f"{name} {shape} b={b}: error {err.min():+.3f}..{err.max():+.3f}"


@pytest.mark.parametrize("shape", ["strip", "disc"])
@pytest.mark.parametrize("name", BEKKER_PRESETS)
def test_two_plate_fit_recovers_bekker(name, shape):
    bk = presets.bekker(name)
    b1, b2 = WIDTHS
    z1, p1 = in_range(curve(name, b1, shape))
    z2, p2 = in_range(curve(name, b2, shape))
    n, k_c, k_phi = calibration.fit_bekker(b1, z1, p1, b2, z2, p2)
    assert n == pytest.approx(bk.n, abs=0.1)
    assert k_phi == pytest.approx(bk.k_phi, rel=0.15)
    if name == "lete_sand":               # k_c is ill-conditioned unless k_c/b matters
        assert k_c == pytest.approx(bk.k_c, rel=0.30)


def test_fit_bekker_is_exact_on_bekker_curves():
    bk = presets.bekker("lete_sand")
    z = np.linspace(Z_LO, Z_HI, 30)
    n, k_c, k_phi = calibration.fit_bekker(0.1, z, bk.pressure(z, 0.1), 0.2, z, bk.pressure(z, 0.2))
    assert (n, k_c, k_phi) == pytest.approx((bk.n, bk.k_c, bk.k_phi), rel=1e-9)


@pytest.mark.parametrize("shape", ["strip", "disc"])
def test_pulverulent_follows_its_exponential_law(shape):
    p = presets.get("pulverulent")
    assert p.hardening == "exponential"
    for b in WIDTHS:
        z, pr = in_range(curve("pulverulent", b, shape))
        target = p.p0 * np.expm1(z / p.s0)
        err = pr / target - 1
        assert np.abs(err).max() < 0.10, f"b={b}: {err.min():+.3f}..{err.max():+.3f}"
        # convex, exponential: the log-slope of p tends to 1/s0
        assert np.all(np.diff(pr, 2) > 0)


@pytest.mark.parametrize("shape", ["strip", "disc"])
@pytest.mark.parametrize("name", ["dry_sand", "lete_sand"])
def test_plate_sinkage_is_resolution_independent(name, shape):
    bk = presets.bekker(name)
    b = 0.1
    p_star = float(bk.pressure(0.03, b))
    z = []
    for cell in (0.02, 0.01):
        c = curve(name, b, shape, cell)
        assert np.all(np.diff(c.p) > 0) and c.p[0] < p_star < c.p[-1]
        z.append(np.interp(p_star, c.p, c.z))
    assert z[1] == pytest.approx(0.03, rel=0.10)
    assert abs(z[0] / z[1] - 1) < 0.05


# --- a rigid wheel ---------------------------------------------------------------------

WHEEL_D, WHEEL_B = 0.5, 0.15             # diameter and width [m]
LOADS = (120.0, 350.0)                   # [N], used by no calibration


def _wheel(name, load, *, speed=0.0, travel=0.0, cell=0.01, t_settle=1.5):
    """A rigid cylinder (diameter WHEEL_D) on a 2D carpet whose strip width is
    the wheel width. The cylinder presses the surface masses through the
    carpet's implicit contact: for a mass at distance r from the centre, the
    normal is radial (centre -> mass) and the penetration is R - r. Its centre
    height Z is a 1-DOF body of mass W/g that we integrate ourselves, under a
    load ramped to W over half the settling time and a light damper that does
    no work at rest; then, if ``speed`` > 0, it is towed along x at that speed
    (frictionless contact: rolling and sliding press the soil alike).
    Returns the history (x, sinkage, vertical soil force, horizontal soil force)."""
    R = WHEEL_D / 2
    soil = Carpet(name, extent=(-0.4, travel + 0.4), cell=cell, dims=2, width=WHEEL_B)
    m = soil.model
    ct, st = soil.contact, soil.state
    k_node = 100 * m.params.k_vert * m.cell_area        # well above the soil's stiffness
    x0, z0 = m.x, m.rest_z[-1, 0]
    M = load / 9.81
    c_damp = 50.0 * M
    X, Z, V = 0.0, R + z0.max(), 0.0
    h = 0.9 * soil.dt_stable
    n_settle = int(t_settle / h)
    n_tow = int(round(travel / speed / h)) if speed > 0 else 0
    hist = np.empty((n_settle + n_tow, 4))
    for s in range(n_settle + n_tow):
        W = load * min(1.0, s / (0.5 * n_settle))
        U = speed if s >= n_settle else 0.0
        dx = x0 + st.u[0, -1, 0] - X
        dz = z0 + st.u[2, -1, 0] - Z
        r = np.hypot(dx, dz)
        nx, nz = dx / r, dz / r
        ct["n"][0, 0] = nx
        ct["n"][2, 0] = nz
        ct["k"][0] = np.where(r < R + 0.01, k_node, 0.0)
        ct["pen"][0] = R - r
        ct["vn"][0] = U * nx + V * nz
        soil._substep(h)
        fz = -(ct["f"][0] * nz).sum()                    # reaction on the wheel
        fx = -(ct["f"][0] * nx).sum()
        V += h * (fz - W - c_damp * V) / M
        Z += h * V
        X += h * U
        hist[s] = (X, R - Z, fz, fx)
    return hist


def _static_bekker_sinkage(bk, load, D, b):
    """Sinkage of a cylinder pressed vertically, Bekker's local pressure over
    the whole (symmetric) arc: W = b ∫ (k_c/b + k_φ) z(x)ⁿ dx, z(x) the depth
    of the circle below the original surface. Solved by bisection."""
    R = D / 2
    k = bk.k_c / b + bk.k_phi

    def force(z0):
        half = math.sqrt(R * R - (R - z0) ** 2)
        x = np.linspace(-half, half, 4001)
        depth = np.maximum(z0 - (R - np.sqrt(R * R - x * x)), 0.0)
        f = b * k * depth ** bk.n
        return float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(x)))

    lo, hi = 1e-6, 0.2
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if force(mid) < load else (lo, mid)
    return 0.5 * (lo + hi)


@pytest.mark.parametrize("load", LOADS)
@pytest.mark.parametrize("name", ["dry_sand", "lunar"])
def test_towed_rigid_wheel_sinks_as_bekker_says(name, load):
    """Bekker's wheel formula z0 = [3W/((3-n)(k_c + b k_φ)√D)]^(2/(2n+1))
    assumes soil reaction on the front half of the rim only (the rut behind
    does not spring back): the steady state of a wheel moving on plastic
    soil. Tow the settled wheel 0.5 m and compare its steady sinkage; the
    horizontal force it needs is the compaction resistance, the work of
    digging the rut: R_c = b (k_c/b + k_φ) zⁿ⁺¹/(n+1) at the actual sinkage."""
    bk = presets.bekker(name)
    hist = _wheel(name, load, speed=0.05, travel=0.5)
    steady = hist[hist[:, 0] > 0.3]
    z = steady[:, 1].mean()
    z_bekker = bk.wheel_sinkage(load, WHEEL_D, WHEEL_B)
    assert z == pytest.approx(z_bekker, rel=0.15)
    assert np.ptp(steady[:, 1]) < 0.05 * z                       # steady
    assert steady[:, 2].mean() == pytest.approx(load, rel=0.01)  # carries the wheel
    r_c = WHEEL_B * (bk.k_c / WHEEL_B + bk.k_phi) * z ** (bk.n + 1) / (bk.n + 1)
    assert -steady[:, 3].mean() == pytest.approx(r_c, rel=0.10)


@pytest.mark.parametrize("load", LOADS)
@pytest.mark.parametrize("name", ["dry_sand", "lunar"])
def test_static_rigid_wheel_sinkage(name, load):
    """A wheel set down and left to settle presses the whole arc, so it sinks
    less than Bekker's (moving-wheel) formula: Bekker's pressure integrated
    over the symmetric arc is the oracle (z_static ≈ 2^(-2/(2n+1)) z0)."""
    bk = presets.bekker(name)
    hist = _wheel(name, load)
    z = hist[-1, 1]
    assert np.ptp(hist[-200:, 1]) < 0.01 * z                       # settled
    assert hist[-200:, 2].mean() == pytest.approx(load, rel=0.01)   # at rest on the soil
    z_static = _static_bekker_sinkage(bk, load, WHEEL_D, WHEEL_B)
    assert z == pytest.approx(z_static, rel=0.15)
    assert z < bk.wheel_sinkage(load, WHEEL_D, WHEEL_B)
