"""From terramechanics to carpet parameters.

Users think in Bekker ``(k_c, k_φ, n)``, Mohr–Coulomb ``(c, φ)`` and Janosi
``K`` (see Wong, *Theory of Ground Vehicles*, 4th ed., §2). The carpet maps
them onto its links (DESIGN §2.6):

- ``k_φ, n`` -> hardening of the compression anchors. Bekker's ``z`` is the
  plate's whole sinkage, which in the carpet is the anchors' plastic
  compression ``S`` plus the elastic give of the anchor (``p/k_vert``) and of
  the body's contact (``p/(CONTACT_STIFFNESS_RATIO k_vert)``, the MuJoCo
  coupler's). So the plastic threshold is the power law ``k_φ' S^n'`` fitted
  (log–log, over the sinkage range) to ``S = z - p/k_e`` on Bekker's curve
  ``p = k_φ zⁿ``; it follows the total sinkage to < 1 % over 5-80 mm, where
  putting Bekker's law on ``S`` alone made every plate sink 3-4 % more (its
  elastic share), 4-5 % through the coupler's softer contact;
- ``k_c`` -> yield of the neighbour links' vertical shear (scaled like
  ``k_φ``, on the same hardening variable ``S^n'``): at a plate's edge
  they carry ``k_c zⁿ / 2`` per unit perimeter into the soil around it,
  which over the area of a strip of width ``b`` (or a disc of radius ``b``)
  is ``(k_c / b) zⁿ``;
- ``c, φ`` -> Mohr–Coulomb cap of the tangential anchors; ``K`` -> their
  stiffness: at the soil's working pressure ``σ_w`` (see
  :func:`working_pressure`) the bilinear law reaches ``τ_max`` at
  ``j = SHEAR_YIELD_K · K``, with the same shear work as Janosi's curve
  once mobilised (see :data:`SHEAR_YIELD_K`);
- elastic stiffnesses are chosen stiff enough that sinkage is plastic
  (elastic share below ``1/ELASTIC_RATIO`` of the total over the range).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import _validate as v
from ..terramechanics import bekker_wheel_sinkage
from .params import SoilParams

#: the anchors' bilinear shear law yields at j = SHEAR_YIELD_K · K: Janosi's
#: τ_max (1 - exp(-j/K)) falls short of τ_max by the work τ_max K in all (its
#: integral from 0 to j is τ_max (j - K) once j >> K), a bilinear law that
#: yields at j_y by τ_max j_y / 2: the same work for j_y = 2K (Janosi at 86 %
#: there). Yielding at K (63 %) overshoots Janosi by up to 37 % in between:
#: measured on a driven wheel (validation.wheel), its torque rose 40-50 %
#: above Wong–Reece's at slip 0.3-0.6 on dry sand
SHEAR_YIELD_K = 2.0
#: sinkage range [m] over which presets are calibrated and checked
Z_RANGE = (0.005, 0.05)
#: k_vert is this many times the largest secant modulus p/z of the Bekker curve
ELASTIC_RATIO = 30.0
#: the edge links reach their yield at this fraction of the edge offset ...
EDGE_YIELD_FRACTION = 0.2
#: ... for this cell size [m] at the small end of the range
EDGE_REF_CELL = 0.02
#: the MuJoCo coupler's contact stiffness per area, as a multiple of k_vert
#: (mjsoil.cosim.coupler uses it): its give is part of a body's sinkage, so
#: the plastic law leaves room for it
CONTACT_STIFFNESS_RATIO = 3.0
#: sinkage range [m] of the plastic-law fit (plates to 50 mm, wheels to 80 mm)
FIT_RANGE = (0.005, 0.08)


@dataclass(frozen=True)
class BekkerSoil:
    """A soil in terramechanics units (SI).

    ``n`` [-], ``k_c`` [N/m^(n+1)], ``k_phi`` [N/m^(n+2)], ``cohesion`` [Pa],
    ``friction_angle`` [deg], ``janosi_k`` [m], ``density`` [kg/m³].
    """

    name: str
    n: float
    k_c: float
    k_phi: float
    cohesion: float
    friction_angle: float
    janosi_k: float = 0.025
    density: float = 1600.0
    source: str = ""

    def __post_init__(self):
        v.in_range("n", self.n, 0.0, 3.0, lo_open=True)
        v.nonnegative("k_c", self.k_c, "N/m^(n+1)")
        v.positive("k_phi", self.k_phi, "N/m^(n+2)")
        v.nonnegative("cohesion", self.cohesion, "Pa")
        v.in_range("friction_angle", self.friction_angle, 0.0, 90.0, "deg", hi_open=True)
        v.positive("janosi_k", self.janosi_k, "m")
        v.positive("density", self.density, "kg/m^3")

    def pressure(self, z, b):
        """Bekker plate pressure ``(k_c/b + k_φ) zⁿ`` [Pa] at sinkage ``z`` [m]
        for a plate of smaller dimension ``b`` [m] (radius for a disc)."""
        z = np.asarray(z, float)
        return (self.k_c / b + self.k_phi) * np.maximum(z, 0.0) ** self.n

    def shear_strength(self, sigma):
        """Mohr–Coulomb ``c + σ tan φ`` [Pa]."""
        return self.cohesion + np.asarray(sigma, float) * math.tan(math.radians(self.friction_angle))

    def wheel_sinkage(self, load, diameter, width):
        """Static sinkage [m] of a rigid wheel (Bekker):
        ``z0 = [3 W / ((3 - n)(k_c + b k_φ) √D)]^(2/(2n+1))``."""
        return bekker_wheel_sinkage(load, diameter, width, self.n, self.k_c, self.k_phi)


def calibrate(soil: BekkerSoil, *, layer_thickness: float = 0.05, dig: float = 0.05,
              contact_friction: float | None = None, z_range=Z_RANGE) -> SoilParams:
    """Carpet parameters that reproduce ``soil``'s plate and shear curves."""
    zlo, zhi = (v.positive("z_range[0]", z_range[0], "m"), v.positive("z_range[1]", z_range[1], "m"))
    if zhi <= zlo:
        raise ValueError(f"z_range = {z_range!r} is invalid: need z_min < z_max")
    n = soil.n
    # largest secant modulus k_φ z^(n-1) over the range: at z_min for n < 1, z_max otherwise
    secant = soil.k_phi * max(zlo ** (n - 1), zhi ** (n - 1))
    k_vert = ELASTIC_RATIO * secant
    # edge links: yield force per unit length k_c zⁿ/2 (times π/4 on a grid) reached
    # after an offset EDGE_YIELD_FRACTION·z at z_min with EDGE_REF_CELL cells
    g_shear = (math.pi / 4 * 0.5 * soil.k_c * EDGE_REF_CELL * max(zlo ** (n - 1), zhi ** (n - 1))
               / EDGE_YIELD_FRACTION)
    k_phi, n_plastic = plastic_law(soil, k_vert, z_range=(zlo, max(zhi, FIT_RANGE[1])))
    tan_phi = math.tan(math.radians(soil.friction_angle))
    k_horiz = ((soil.cohesion + working_pressure(soil, z_range) * tan_phi)
               / (SHEAR_YIELD_K * soil.janosi_k))
    mu = contact_friction if contact_friction is not None else max(0.8, 1.2 * tan_phi)
    return SoilParams(
        name=soil.name, bulk_density=soil.density, layer_thickness=layer_thickness,
        k_vert=k_vert, hardening="power", k_phi=k_phi, n=n_plastic,
        k_c=soil.k_c * k_phi / soil.k_phi,
        g_shear=g_shear, tension=soil.cohesion, k_horiz=k_horiz, cohesion=soil.cohesion,
        friction_angle=soil.friction_angle, janosi_k=soil.janosi_k, k_plane=g_shear,
        dig=dig, contact_friction=mu)


def working_pressure(soil: BekkerSoil, z_range=Z_RANGE) -> float:
    """The normal pressure [Pa] a vehicle's wheel or foot puts on ``soil``:
    Bekker's wide-plate pressure ``k_φ z_wⁿ`` at the middle (geometric mean)
    ``z_w`` of the calibrated sinkage range.

    Janosi's shear curve ``τ_max (1 - exp(-j/K))`` starts at the slope
    ``(c + σ tan φ)/K``, which grows with the normal stress; the anchors have
    one slope, taken here. A fixed 10 kPa (as before) made a LETE-sand wheel
    at its working ~200 kPa mobilise its shear ~17x too slowly: a driven
    wheel's torque half of Wong–Reece's and a towed wheel skidding (slip
    -0.79) instead of rolling."""
    zlo, zhi = z_range
    return soil.k_phi * math.sqrt(zlo * zhi) ** soil.n


def plastic_law(soil: BekkerSoil, k_vert: float, *, z_range=FIT_RANGE,
                contact_ratio: float = CONTACT_STIFFNESS_RATIO) -> tuple[float, float]:
    """``(k_φ', n')`` [N/m^(n'+2)], [-] of the anchors' plastic threshold
    ``k_φ' S^n'`` such that the plastic compression ``S`` plus the elastic
    give of anchor and contact, ``p/k_e`` with
    ``1/k_e = (1 + 1/contact_ratio)/k_vert`` [Pa/m], is Bekker's sinkage ``z``
    at ``p = k_φ zⁿ``: a least-squares power law in log–log over ``z_range``
    [m]."""
    k_e = k_vert / (1.0 + 1.0 / v.positive("contact_ratio", contact_ratio))
    z = np.geomspace(z_range[0], z_range[1], 64)
    p = soil.k_phi * z ** soil.n
    s = z - p / k_e
    if np.any(s <= 0.0):
        raise ValueError(f"k_vert = {k_vert!r} Pa/m is invalid: softer than Bekker's secant "
                         f"modulus, the elastic give alone exceeds the sinkage")
    n_fit, log_k = np.polyfit(np.log(s), np.log(p), 1)
    return float(math.exp(log_k)), float(n_fit)


def fit_bekker(b1: float, z1, p1, b2: float, z2, p2):
    """Bekker ``(n, k_c, k_φ)`` from two plate tests (widths ``b1 < b2`` [m],
    sinkage [m] and pressure [Pa] arrays), as in the reference: ``n`` from the
    log–log slope, then ``k_c = (k1 - k2) b1 b2/(b2 - b1)``,
    ``k_φ = (k2 b2 - k1 b1)/(b2 - b1)`` with ``k_i = p_i/zⁿ``."""
    z1, p1, z2, p2 = (np.asarray(a, float) for a in (z1, p1, z2, p2))
    n1 = np.polyfit(np.log(z1), np.log(p1), 1)[0]
    n2 = np.polyfit(np.log(z2), np.log(p2), 1)[0]
    n = 0.5 * (n1 + n2)
    k1 = np.exp(np.mean(np.log(p1) - n * np.log(z1)))
    k2 = np.exp(np.mean(np.log(p2) - n * np.log(z2)))
    k_c = (k1 - k2) * b1 * b2 / (b2 - b1)
    k_phi = (k2 * b2 - k1 * b1) / (b2 - b1)
    return float(n), float(k_c), float(k_phi)
