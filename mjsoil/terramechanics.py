"""Classical terramechanics, as references for the simulated soil (issue #11).

Pure Python and NumPy; SI units throughout (angles of friction in degrees, as
everywhere in mjsoil). Each function is a textbook model with its own limits:

- :func:`bekker_pressure`, :func:`bekker_plate_sinkage`: Bekker's plate law
  ``p = (k_c/b + k_φ) zⁿ`` (Bekker 1956; Wong, *Theory of Ground Vehicles*,
  4th ed., ch. 2, "Wong" below). Reference for simulated plate (bevameter)
  tests; valid for a plate of smaller dimension ``b`` over the sinkage range
  the parameters were fitted on (about 5-50 mm for the presets).
- :func:`bekker_wheel_sinkage`: Bekker's closed form for the sinkage of a
  rigid wheel rolling on plastic soil, ``z0 = [3W/((3-n)(k_c + b k_φ)√D)]^(2/(2n+1))``
  (Wong). It assumes small sinkage (the rim replaced by its parabola,
  ``x² ≈ D (z0 - z)``) and replaces the integral ``½∫₀¹ tⁿ (1-t)^(-½) dt
  = ½ B(n+1, ½)`` by ``(3-n)/3``; the two agree exactly for ``n = 0`` and
  ``n = 1``, within 6 % of the load for ``0 < n ≤ 1.2``, and the closed
  form's load falls 19 % short at ``n = 1.6`` (snow).
- :func:`bekker_wheel_sinkage_exact`: the same model without either
  approximation: Bekker's pressure integrated over the true circular arc.
  Small sinkage: it tends to the parabola's ``W = ½ B(n+1, ½) b k √D z0^(n+½)``
  with a relative load deficit ``1.5 z0 / ((2n+3) D)`` to first order; for
  deep sinkage the arc is shorter than the parabola, so the wheel sinks more
  than the closed form says. The reference for a simulated towed wheel's
  steady sinkage (front arc) and a wheel set down and settled (both arcs).
- :func:`compaction_resistance`: Bekker's ``R_c = b k z0^(n+1)/(n+1)``, the
  work of digging the rut per unit travel; the motion resistance of a towed
  rigid wheel on a soil that neither bulldozes nor rebounds.
- :func:`bulldozing_resistance`, :func:`terzaghi_factors`: soil pushed ahead
  of a wheel or blade, ``R_b = b (0.67 c z K_pc + 0.5 γ z² K_pγ)`` (Bekker,
  as given by Wong), from Terzaghi's bearing capacity factors; an order
  of magnitude for deep sinkage only (it has no wheel geometry).
- :func:`janosi_shear`: Mohr–Coulomb strength reached along Janosi and
  Hanamoto's exponential shear curve (Wong); the reference for simulated
  shear-box tests.
- :func:`wong_reece`: the stress distribution around a rigid driven wheel of
  Wong and Reece (J. Terramechanics 4(1), 1967, part I), solved for the
  entry angle that carries the load; drawbar pull, torque and sinkage against
  slip. The reference for simulated single-wheel tests. Valid for a smooth
  rigid wheel (no grousers) in steady motion on level, homogeneous soil;
  ``c1, c2`` are empirical (sand by default); a towed or braked wheel (slip
  < 0) uses the driven-wheel stress distribution with the shear direction
  following the sign of the shear displacement, a simplification of part II.

Angles on the rim ``θ`` are measured from the downward vertical, positive
towards the direction of travel: the rim enters the soil at ``θ1`` (sinkage
``z0 = r (1 - cos θ1)``) and leaves it at ``θ2 ≤ 0``.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from . import _validate as v

#: Wong–Reece coefficients of the angle of maximum normal stress
#: θ_m = (c1 + c2 s) θ1 for sand (Wong & Reece 1967, part I; Wong);
#: for clay c1 ≈ 0.18 (:data:`WONG_REECE_C1_CLAY`) with the same c2
WONG_REECE_C1 = 0.43
WONG_REECE_C2 = 0.32
WONG_REECE_C1_CLAY = 0.18
#: Gauss–Legendre nodes per region of the rim (see _rim_quadrature)
NODES = 96


# --- Bekker pressure and sinkage -----------------------------------------------------

def _bekker_k(b, n, k_c, k_phi, n_max=None):
    """Validated ``k = k_c/b + k_φ`` [N/m^(n+2)] and ``n``."""
    b = v.positive("b", b, "m")
    n = v.in_range("n", n, 0.0, n_max, lo_open=True, hi_open=True) if n_max else v.positive("n", n)
    k_c = v.nonnegative("k_c", k_c, "N/m^(n+1)")
    k_phi = v.positive("k_phi", k_phi, "N/m^(n+2)")
    return k_c / b + k_phi, n


def bekker_pressure(z, b, n, k_c, k_phi):
    """Bekker's plate pressure [Pa] ``(k_c/b + k_φ) zⁿ``.

    ``z`` [m] sinkage (scalar or array, ≥ 0); ``b`` [m] the plate's smaller
    dimension (width of a strip, radius of a disc); ``n`` [-] the sinkage
    exponent (> 0); ``k_c`` [N/m^(n+1)] the cohesive and ``k_phi``
    [N/m^(n+2)] the frictional modulus.
    """
    k, n = _bekker_k(b, n, k_c, k_phi)
    z = v.finite_array("z", z)
    if np.any(z < 0):
        raise ValueError(f"z = {float(z.min())!r} m is invalid: valid range is [0, inf)")
    p = k * z ** n
    return float(p) if p.ndim == 0 else p


def bekker_plate_sinkage(p, b, n, k_c, k_phi):
    """Sinkage [m] of a plate under pressure ``p`` [Pa] (scalar or array, ≥ 0):
    the inverse of :func:`bekker_pressure`, ``z = (p / (k_c/b + k_φ))^(1/n)``.
    Other parameters as there."""
    k, n = _bekker_k(b, n, k_c, k_phi)
    p = v.finite_array("p", p)
    if np.any(p < 0):
        raise ValueError(f"p = {float(p.min())!r} Pa is invalid: valid range is [0, inf)")
    z = (p / k) ** (1.0 / n)
    return float(z) if z.ndim == 0 else z


def _wheel_args(W, D, b):
    return (v.positive("W", W, "N"), v.positive("D", D, "m"), v.positive("b", b, "m"))


def bekker_wheel_sinkage(W, D, b, n, k_c, k_phi):
    """Bekker's closed-form sinkage [m] of a rigid wheel rolling on plastic soil,
    ``z0 = [3W / ((3-n)(k_c + b k_φ) √D)]^(2/(2n+1))``.

    ``W`` [N] vertical load; ``D`` [m] wheel diameter; ``b`` [m] wheel width;
    ``n`` [-] in (0, 3); ``k_c`` [N/m^(n+1)], ``k_phi`` [N/m^(n+2)] Bekker's
    moduli. Small-sinkage approximation (see the module docstring and
    :func:`bekker_wheel_sinkage_exact`).
    """
    W, D, b = _wheel_args(W, D, b)
    k, n = _bekker_k(b, n, k_c, k_phi, n_max=3.0)
    return (3.0 * W / ((3.0 - n) * b * k * math.sqrt(D))) ** (2.0 / (2.0 * n + 1.0))


def bekker_wheel_sinkage_exact(W, D, b, n, k_c, k_phi, *, contact="front", nodes=NODES):
    """Sinkage [m] at which Bekker's pressure over the true circular arc carries
    the load: ``W = b ∫ p(z(θ)) r cos θ dθ`` with ``z(θ) = r (cos θ - cos θ1)``,
    ``r = D/2``, solved for ``z0 = r (1 - cos θ1)``.

    ``contact="front"``: the arc ``0 ≤ θ ≤ θ1`` in front of the bottom, as in
    Bekker's closed form (a rolling wheel on plastic soil, no rebound behind);
    ``"both"``: the symmetric arc ``-θ1 ≤ θ ≤ θ1`` of a wheel pressed straight
    down. ``nodes``: Gauss–Legendre nodes on the arc. Other parameters as
    :func:`bekker_wheel_sinkage` (``n`` > 0). Raises ValueError if the load
    would sink the wheel deeper than its radius.
    """
    W, D, b = _wheel_args(W, D, b)
    k, n = _bekker_k(b, n, k_c, k_phi)
    v.choice("contact", contact, ("front", "both"))
    nodes = v.positive_int("nodes", nodes, 2)
    r = 0.5 * D
    sides = 2.0 if contact == "both" else 1.0

    def load(theta1):
        th, w = _rim_quadrature(0.0, theta1, nodes, cluster="hi")
        sigma = k * (r * (np.cos(th) - math.cos(theta1))) ** n
        return sides * b * r * float(np.sum(w * sigma * np.cos(th)))

    theta1 = _entry_angle(load, W)
    return r * (1.0 - math.cos(theta1))


def compaction_resistance(W, D, b, n, k_c, k_phi):
    """Bekker's compaction resistance [N] of a rigid wheel,
    ``R_c = b (k_c/b + k_φ) z0^(n+1) / (n+1)`` at the closed-form sinkage
    ``z0`` of :func:`bekker_wheel_sinkage` (same parameters): the vertical work
    of compacting a rut of width ``b`` to depth ``z0``, per unit travel."""
    z0 = bekker_wheel_sinkage(W, D, b, n, k_c, k_phi)
    return b * (k_c / b + k_phi) * z0 ** (n + 1.0) / (n + 1.0)


# --- shear and bulldozing ------------------------------------------------------------

def janosi_shear(j, c, phi, sigma, K):
    """Janosi–Hanamoto shear stress [Pa] ``(c + σ tan φ)(1 - exp(-|j|/K))``,
    signed as the shear displacement.

    ``j`` [m] shear displacement (scalar or array, either sign); ``c`` [Pa]
    cohesion; ``phi`` [deg] friction angle in [0, 90); ``sigma`` [Pa] normal
    stress (≥ 0, scalar or array); ``K`` [m] shear deformation modulus (> 0):
    the displacement at which the stress reaches 63 % of the strength.
    """
    c = v.nonnegative("c", c, "Pa")
    phi = v.in_range("phi", phi, 0.0, 90.0, "deg", hi_open=True)
    K = v.positive("K", K, "m")
    j = v.finite_array("j", j)
    sigma = v.finite_array("sigma", sigma)
    if np.any(sigma < 0):
        raise ValueError(f"sigma = {float(sigma.min())!r} Pa is invalid: valid range is [0, inf)")
    tau = _janosi(j, c, math.tan(math.radians(phi)), sigma, K)
    return float(tau) if tau.ndim == 0 else tau


def _janosi(j, c, tan_phi, sigma, K):
    # Mohr–Coulomb strength, mobilised along Janosi's curve; -expm1 keeps the
    # initial slope c/K exact for tiny displacements
    return np.sign(j) * (c + sigma * tan_phi) * -np.expm1(-np.abs(j) / K)


def terzaghi_factors(phi):
    """Terzaghi's bearing capacity factors ``(N_c, N_q, N_γ)`` [-] for a friction
    angle ``phi`` [deg] in [0, 50].

    ``N_q = a² / (2 cos²(45° + φ/2))`` with ``a = exp((3π/4 - φ/2) tan φ)`` and
    ``N_c = (N_q - 1) cot φ`` (``1 + 3π/2`` at φ = 0) are Terzaghi's closed
    forms (Terzaghi, *Theoretical Soil Mechanics*, 1943). Terzaghi gave
    ``N_γ`` only as a chart (and its published readings differ by 10-30 %):
    here Meyerhof's form ``(N_q - 1) tan(1.4 φ)`` with Terzaghi's ``N_q``, a
    common pairing; 2 % from Terzaghi's 19.7 at 30°, 15-30 % low below 25°
    and 20 % high at 40°, and zero at φ = 0.
    """
    phi = v.in_range("phi", phi, 0.0, 50.0, "deg")
    f = math.radians(phi)
    a = math.exp((0.75 * math.pi - 0.5 * f) * math.tan(f))
    n_q = a * a / (2.0 * math.cos(0.25 * math.pi + 0.5 * f) ** 2)
    n_c = (n_q - 1.0) / math.tan(f) if phi > 0 else 1.0 + 1.5 * math.pi
    n_gamma = (n_q - 1.0) * math.tan(1.4 * f)
    return n_c, n_q, n_gamma


def bulldozing_resistance(z, b, c, phi, gamma):
    """Bulldozing resistance [N] of a wheel or blade of width ``b`` [m] pushing
    soil ahead of it over depth ``z`` [m] (≥ 0):
    ``R_b = b (0.67 c z K_pc + 0.5 γ z² K_pγ)`` with
    ``K_pc = (N_c - tan φ) cos² φ`` and ``K_pγ = (2 N_γ / tan φ + 1) cos² φ``
    (Bekker, *Introduction to Terrain-Vehicle Systems*, 1969, as given in
    Wong, *Theory of Ground Vehicles*; factors from :func:`terzaghi_factors`).

    ``c`` [Pa] cohesion; ``phi`` [deg] friction angle in [0, 50]; ``gamma``
    [N/m³] unit weight of the soil (density × g). A blade formula: for a
    wheel, use its sinkage as ``z``; it matters only once the sinkage is a
    sizeable fraction of the wheel radius.
    """
    z = v.nonnegative("z", z, "m")
    b = v.positive("b", b, "m")
    c = v.nonnegative("c", c, "Pa")
    gamma = v.nonnegative("gamma", gamma, "N/m^3")
    n_c, _, n_gamma = terzaghi_factors(phi)
    f = math.radians(phi)
    cos2 = math.cos(f) ** 2
    k_pc = (n_c - math.tan(f)) * cos2
    # N_γ / tan φ -> 0 as φ -> 0 (N_q -> 1): Rankine's K_p = 1 of a frictionless soil
    n_gamma_over_tan = n_gamma / math.tan(f) if phi > 0 else 0.0
    k_pg = (2.0 * n_gamma_over_tan + 1.0) * cos2
    return b * (0.67 * c * z * k_pc + 0.5 * gamma * z * z * k_pg)


# --- Wong–Reece rigid wheel ----------------------------------------------------------

@dataclass(frozen=True)
class WheelSolution:
    """Steady state of a rigid wheel on soil (:func:`wong_reece`).

    ``sinkage`` [m] ``z0 = r (1 - cos θ1)``; ``drawbar_pull`` [N] net horizontal
    force on the wheel along the travel, ``thrust - resistance``; ``torque``
    [N·m] driving torque the soil resists; ``vertical_force`` [N] the soil's
    integrated vertical reaction (equals the load); ``thrust`` [N] horizontal
    component of the shear stress; ``resistance`` [N] horizontal component of
    the normal stress (compaction); ``entry_angle``, ``exit_angle``,
    ``max_stress_angle`` [rad] θ1, θ2, θ_m; ``slip`` [-].
    """

    sinkage: float
    drawbar_pull: float
    torque: float
    vertical_force: float
    thrust: float
    resistance: float
    entry_angle: float
    exit_angle: float
    max_stress_angle: float
    slip: float


def _soil_terms(soil):
    """``(n, k_c, k_phi, c [Pa], phi [deg], K [m])`` of a duck-typed soil:
    ``c, phi, K`` or :class:`~mjsoil.soil.calibration.BekkerSoil`'s
    ``cohesion, friction_angle, janosi_k``."""
    def get(*names):
        for name in names:
            if hasattr(soil, name):
                return getattr(soil, name)
        raise ValueError(f"soil {soil!r} has no attribute {' or '.join(names)}")
    return (get("n"), get("k_c"), get("k_phi"), get("c", "cohesion"),
            get("phi", "friction_angle"), get("K", "janosi_k"))


def wong_reece(W, D, b, slip, soil, *, c1=WONG_REECE_C1, c2=WONG_REECE_C2, rebound=0.0,
               nodes=NODES):
    """Wong–Reece steady state of a rigid wheel at slip ``slip``.

    ``W`` [N] vertical load; ``D`` [m] wheel diameter; ``b`` [m] width;
    ``slip`` [-] ``s = 1 - v/(r ω)`` in (-1, 1): positive for a driven wheel,
    negative for a towed or braked one (skid); ``soil``: any object with
    ``n, k_c, k_phi`` (Bekker, SI) and ``c`` [Pa], ``phi`` [deg], ``K`` [m]
    (or ``cohesion, friction_angle, janosi_k``, as ``BekkerSoil``);
    ``c1, c2`` [-] place the maximum normal stress at ``θ_m = (c1 + c2 s) θ1``
    (defaults: sand; ``0 ≤ c1 + c2 s < 1``); ``rebound`` [-] in [0, 1): the
    soil behind the bottom springs back by this fraction of the sinkage,
    ``cos θ2 = 1 - rebound (1 - cos θ1)`` (0: the rim leaves the soil at the
    bottom, θ2 = 0); ``nodes``: Gauss–Legendre nodes per region.

    Normal stress (Bekker's law along the rim, ``k = k_c/b + k_φ``):
    ``σ = k rⁿ (cos θ - cos θ1)ⁿ`` in front of θ_m, and behind it the same
    profile stretched from θ_m back to θ2,
    ``σ = k rⁿ [cos(θ1 - (θ - θ2)/(θ_m - θ2) (θ1 - θ_m)) - cos θ1]ⁿ``.
    Shear: Janosi with ``j = r [(θ1 - θ) - (1 - s)(sin θ1 - sin θ)]``.
    Forces: ``W = r b ∫ (σ cos θ + τ sin θ) dθ``, ``DP = r b ∫ (τ cos θ - σ sin θ) dθ``,
    ``T = r² b ∫ τ dθ``; θ1 is found by bisection so that the first is ``W``.
    Raises ValueError if no θ1 up to 90° carries the load.
    """
    W, D, b = _wheel_args(W, D, b)
    slip = v.in_range("slip", slip, -1.0, 1.0, lo_open=True, hi_open=True)
    n, k_c, k_phi, c, phi, K = _soil_terms(soil)
    k, n = _bekker_k(b, n, k_c, k_phi)
    c = v.nonnegative("c", c, "Pa")
    tan_phi = math.tan(math.radians(v.in_range("phi", phi, 0.0, 90.0, "deg", hi_open=True)))
    K = v.positive("K", K, "m")
    c1 = v.finite("c1", c1)
    c2 = v.finite("c2", c2)
    ratio = c1 + c2 * slip
    if not 0.0 <= ratio < 1.0:
        raise ValueError(f"c1 + c2*slip = {ratio!r} (c1 = {c1!r}, c2 = {c2!r}, slip = {slip!r}) "
                         f"is invalid: θ_m/θ1 must lie in [0, 1)")
    rebound = v.in_range("rebound", rebound, 0.0, 1.0, hi_open=True)
    nodes = v.positive_int("nodes", nodes, 2)
    r = 0.5 * D

    def stresses(theta1):
        theta2 = -math.acos(1.0 - rebound * (1.0 - math.cos(theta1)))
        theta_m = ratio * theta1
        # the normal stress vanishes like a power n at both ends of the rim:
        # cluster the nodes there (front region towards θ1, rear towards θ2)
        tf, wf = _rim_quadrature(theta_m, theta1, nodes, cluster="hi")
        sf = k * (r * (np.cos(tf) - math.cos(theta1))) ** n
        if theta_m > theta2:
            tr, wr = _rim_quadrature(theta2, theta_m, nodes, cluster="lo")
            equiv = theta1 - (tr - theta2) / (theta_m - theta2) * (theta1 - theta_m)
            sr = k * (r * np.maximum(np.cos(equiv) - math.cos(theta1), 0.0)) ** n
            tf, wf, sf = np.concatenate([tr, tf]), np.concatenate([wr, wf]), np.concatenate([sr, sf])
        j = r * ((theta1 - tf) - (1.0 - slip) * (math.sin(theta1) - np.sin(tf)))
        tau = _janosi(j, c, tan_phi, sf, K)
        return tf, wf, sf, tau, theta2, theta_m

    def vertical(theta1):
        th, w, sigma, tau, _, _ = stresses(theta1)
        return r * b * float(np.sum(w * (sigma * np.cos(th) + tau * np.sin(th))))

    theta1 = _entry_angle(vertical, W)
    th, w, sigma, tau, theta2, theta_m = stresses(theta1)
    thrust = r * b * float(np.sum(w * tau * np.cos(th)))
    resistance = r * b * float(np.sum(w * sigma * np.sin(th)))
    return WheelSolution(
        sinkage=r * (1.0 - math.cos(theta1)), drawbar_pull=thrust - resistance,
        torque=r * r * b * float(np.sum(w * tau)), vertical_force=vertical(theta1),
        thrust=thrust, resistance=resistance, entry_angle=theta1, exit_angle=theta2,
        max_stress_angle=theta_m, slip=slip)


# --- numerics ------------------------------------------------------------------------

def _rim_quadrature(a, b, nodes, cluster):
    """Gauss–Legendre nodes and weights on ``[a, b]`` after ``θ = b - (b-a) u²``
    (``cluster="hi"``) or ``θ = a + (b-a) u²`` (``"lo"``), u in [0, 1]: a stress
    that vanishes like ``|θ - end|ⁿ`` becomes ``u^(2n+1)``, smooth enough for
    Gauss–Legendre to converge fast for any n > 0."""
    u, wu = _unit_nodes(nodes)
    wu = wu * (b - a)
    th = b - (b - a) * u * u if cluster == "hi" else a + (b - a) * u * u
    return th, wu


@functools.lru_cache(maxsize=8)
def _unit_nodes(nodes):
    """Nodes ``u`` on [0, 1] and weights of ``∫ f(θ(u)) 2u du`` (read-only)."""
    x, wx = np.polynomial.legendre.leggauss(nodes)
    u = 0.5 * (x + 1.0)
    w = wx * u                                  # ½ w_x (map onto [0, 1]) times 2u
    u.flags.writeable = w.flags.writeable = False
    return u, w


def _entry_angle(load_of, W, lo=1e-9, hi=0.5 * math.pi):
    """Entry angle θ1 [rad] with ``load_of(θ1) = W``, by bisection on
    (lo, hi]: the soil's reaction grows with the contact arc."""
    most = load_of(hi)
    if most < W:
        raise ValueError(f"W = {W!r} N is invalid: the soil carries at most {most:.6g} N "
                         f"before the wheel sinks to its axle (valid range (0, {most:.6g}])")
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if load_of(mid) < W:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 4.0 * np.finfo(float).eps * hi:
            break
    return 0.5 * (lo + hi)
