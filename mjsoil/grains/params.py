"""Parameters of a kind of grain (paper §4.1), in SI units, and the pair laws
they make.

A :class:`GrainParams` is one kind of grain and the law between two grains of
that kind; an agglomerate mixes one or two kinds (Fig. 2c: two agglomerates
with thresholds ``S`` and ``S'`` and two grain sizes). Between two kinds the
pair law is the *weaker* of the two (smaller stiffness, cohesion, threshold and
friction, collision only if either kind is cohesionless): the joint between
the two agglomerates is where the mix is weak, which is what makes Fig. 2c's
soil "sandy" (§4.1: "the cohesion is low which makes the reorganization of the
grains easier").

Distances in a law are measured from contact: two grains of radii ``r_a``,
``r_b`` are at rest at ``r0 = r_a + r_b``; the cohesive well and the breaking
threshold lie ``break_gap`` beyond it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import _validate as v
from ..soil import laws

#: the pair laws: the paper's collision, and its two cohesive profiles
LAWS = ("collision", "one_minimum", "two_minima")
#: breakpoints per profile in the kernel's tables (the two-minimum curve's 7)
N_BREAKPOINTS = 7
#: acceleration of gravity [m/s^2] used by the parameter mapping
G = 9.81
#: friction mappings of :meth:`GrainParams.from_material`
FRICTION_MAPPINGS = ("contact", "repose")
#: measured angle of repose [deg] of a cohesionless heap against the grains'
#: contact friction mu [-]: ``(mu, angle)`` rows, angle increasing. Grains are
#: point masses: they slide but cannot roll, so a heap stands far steeper than
#: tan(angle) = mu (mu = tan 32 deg stands as a near-vertical column). Measured
#: by :func:`mjsoil.grains.pile.lift_pile` (a cylinder of radius 4 cm filled
#: with a 9 cm loose lattice, about 4000 grains, lifted at 0.05 m/s; the flanks
#: fitted between 0.2 and 0.8 of the heap's height, mean of 8 sectors; seed 0;
#: mu = 0.30 on seeds 1, 2: 32.09, 31.91 deg)
#: on the 'sand' grains: 2 mm quartz, overlap 1 % of a diameter under 10 cm,
#: restitution 0.3, tangential stiffness 2/7 of the normal. See
#: docs/agglomerates.md, "A sand pile's angle of repose".
REPOSE_TABLE = ((0.25, 23.73), (0.28, 28.05), (0.30, 32.11), (0.32, 35.72), (0.35, 39.59))


@dataclass(frozen=True)
class GrainParams:
    """One kind of grain and the law between two grains of that kind.

    - ``radius`` [m], ``density`` [kg/m^3] of the grain's material (a grain
      is a point mass ``rho 4/3 pi r^3``, in 2D too: a slab of spheres);
    - ``stiffness`` k [N/m] of the hard core (the collision's repulsion);
    - ``damping`` z [N s/m]: normal viscosity, acting only within the threshold;
    - ``friction`` mu [-], ``tangential_damping`` gt [N s/m] and
      ``tangential_stiffness`` kt [N/m]: the tangential force between grains
      in contact (and against the walls), capped at ``mu f_n``. With
      ``kt = 0``, ``gt |v_t|`` against the sliding: a regularised Coulomb law
      without history, cheap, but it creeps — a pile at rest slowly relaxes
      (measured: a sand column slumps below 15 deg and keeps going). With
      ``kt > 0`` an elasto-plastic tangential spring per contact (Cundall–
      Strack, the paper's stick-slip law, DESIGN §3), kept across
      neighbour-list rebuilds: real stiction, needed for an angle of repose;
    - ``law``: ``"collision"`` (repulsive only), ``"one_minimum"`` (Fig. 2a)
      or ``"two_minima"`` (Fig. 3);
    - ``cohesion_force`` [N]: depth of the cohesive well (for ``two_minima``
      the outer, loose well, whose stiffness sets the fragility);
    - ``break_gap`` S [m]: the pair breaks at ``r0 + S``;
    - ``compact_gap`` [m], ``compact_force`` [N] (``two_minima`` only): the
      compressed state sits ``compact_gap`` inside contact, in a well of
      depth ``compact_force`` (deeper: compressed grains are more cohesive).
    """

    radius: float
    density: float
    stiffness: float
    damping: float = 0.0
    friction: float = 0.0
    tangential_damping: float = 0.0
    tangential_stiffness: float = 0.0
    law: str = "collision"
    cohesion_force: float = 0.0
    break_gap: float = 0.0
    compact_gap: float = 0.0
    compact_force: float = 0.0

    def __post_init__(self):
        v.positive("radius", self.radius, "m")
        v.positive("density", self.density, "kg/m^3")
        v.positive("stiffness", self.stiffness, "N/m")
        v.nonnegative("damping", self.damping, "N s/m")
        v.nonnegative("friction", self.friction)
        v.nonnegative("tangential_damping", self.tangential_damping, "N s/m")
        v.in_range("tangential_stiffness", self.tangential_stiffness, 0.0, self.stiffness,
                   "N/m")
        v.choice("law", self.law, LAWS)
        if self.law != "collision":
            v.positive("cohesion_force", self.cohesion_force, "N")
            reach = self.cohesion_force / self.stiffness
            if not self.break_gap > reach:
                raise ValueError(
                    f"break_gap = {self.break_gap!r} m is invalid: the pair must break beyond "
                    f"its cohesion minimum, cohesion_force/stiffness = {reach:.6g} m; valid "
                    f"range is ({reach:.6g}, inf)")
        if self.law == "two_minima":
            v.in_range("compact_gap", self.compact_gap, 0.0, 2.0 * self.radius, "m",
                       lo_open=True, hi_open=True)
            v.positive("compact_force", self.compact_force, "N")

    @property
    def mass(self) -> float:
        """Mass of one grain [kg]."""
        return self.density * 4.0 / 3.0 * math.pi * self.radius ** 3

    @classmethod
    def from_material(cls, radius: float, density: float, cohesion: float,
                      friction_angle: float, *, law: str | None = None,
                      bed_depth: float = 0.1, max_overlap: float = 0.01,
                      restitution: float = 0.3, break_ratio: float = 0.1,
                      solid_fraction: float = 0.6, compact_ratio: float = 0.15,
                      compact_cohesion: float = 3.0,
                      stick_ratio: float = 0.0,
                      friction: str = "contact") -> "GrainParams":
        """Grains from the soil's measurable quantities.

        - ``radius`` [m], ``density`` [kg/m^3]: the grain itself;
        - ``stiffness``: a grain at the bottom of a bed ``bed_depth`` [m]
          deep carries ``F = phi rho g H (2r)^2`` (bulk density
          ``phi rho``, ``phi = solid_fraction``, over one grain's cross
          section); ``k = F / (max_overlap 2r)`` keeps that contact's overlap
          below ``max_overlap`` of a diameter (quasi-rigid grains, §4.1);
        - ``damping``: the pair's normal restitution ``e`` (reduced mass
          ``m/2``): ``z = 2 zeta sqrt(k m/2)``,
          ``zeta = -ln e / sqrt(pi^2 + ln^2 e)``;
        - ``cohesion`` c [Pa]: Rumpf's tensile strength of a packing,
          ``sigma ~ F_bond / d^2`` up to a packing factor of order one, gives
          the well depth ``cohesion_force = c (2r)^2``; 0 gives the
          cohesionless collision;
        - ``friction_angle`` phi [deg] and ``friction``: the inter-grain
          Coulomb cap. ``"contact"``: ``mu = tan phi`` (phi the contact's
          own friction angle); ``"repose"``: phi is the angle of repose the
          heap must stand at, and mu is interpolated (piecewise-linear) in
          the measured :data:`REPOSE_TABLE` (grains that cannot roll need a
          far lower mu than tan phi); phi outside the table's angles is an
          error. The tangential viscosity ``gt`` equals the normal one
          ``z`` (sliding contacts reach the cap within a contact time, and
          the time step is not shortened further);
        - ``stick_ratio``: ``kt = stick_ratio k`` (0: no tangential spring;
          2/7 is the usual elastic-sphere ratio of tangential to normal
          contact stiffness);
        - ``break_ratio``: the threshold S as a fraction of a diameter;
        - ``law="two_minima"``: the compressed state ``compact_ratio`` of a
          diameter inside contact, its well ``compact_cohesion`` times
          deeper than the loose one.
        """
        radius = v.positive("radius", radius, "m")
        density = v.positive("density", density, "kg/m^3")
        cohesion = v.nonnegative("cohesion", cohesion, "Pa")
        phi = v.in_range("friction_angle", friction_angle, 0.0, 90.0, "deg", hi_open=True)
        v.positive("bed_depth", bed_depth, "m")
        v.in_range("max_overlap", max_overlap, 0.0, 0.5, lo_open=True)
        e = v.in_range("restitution", restitution, 0.0, 1.0, lo_open=True)
        v.positive("break_ratio", break_ratio)
        v.in_range("solid_fraction", solid_fraction, 0.0, 1.0, lo_open=True)
        v.in_range("stick_ratio", stick_ratio, 0.0, 1.0)
        v.choice("friction", friction, FRICTION_MAPPINGS)
        mu = math.tan(math.radians(phi)) if friction == "contact" else repose_friction(phi)
        d = 2.0 * radius
        mass = density * 4.0 / 3.0 * math.pi * radius ** 3
        k = solid_fraction * density * G * bed_depth * d * d / (max_overlap * d)
        ln_e = math.log(e)
        zeta = -ln_e / math.sqrt(math.pi ** 2 + ln_e ** 2)
        z = 2.0 * zeta * math.sqrt(k * mass / 2.0)
        if law is None:
            law = "one_minimum" if cohesion > 0.0 else "collision"
        f_c = cohesion * d * d
        extra = {}
        if law == "two_minima":
            extra = dict(compact_gap=v.in_range("compact_ratio", compact_ratio, 0.0, 1.0,
                                                lo_open=True, hi_open=True) * d,
                         compact_force=v.positive("compact_cohesion", compact_cohesion) * f_c)
        return cls(radius=radius, density=density, stiffness=k, damping=z,
                   friction=mu, tangential_damping=z,
                   tangential_stiffness=stick_ratio * k, law=law,
                   cohesion_force=f_c, break_gap=break_ratio * d, **extra)


def repose_friction(angle: float) -> float:
    """Contact friction mu [-] of grains whose heap stands at the angle of
    repose ``angle`` [deg]: :data:`REPOSE_TABLE` interpolated
    piecewise-linearly; outside its measured angles, an error."""
    mus = [r[0] for r in REPOSE_TABLE]
    angles = [r[1] for r in REPOSE_TABLE]
    a = v.in_range("friction_angle", angle, angles[0], angles[-1], "deg (the angles of repose "
                   "measured in REPOSE_TABLE)")
    return float(np.interp(a, angles, mus))


def pair_profile(a: GrainParams, b: GrainParams):
    """The law between a grain of kind ``a`` and one of kind ``b``:
    ``(law_id, dist, force, k, z, mu, gt, kt)`` with the breakpoints ``dist``
    [m], ``force`` [N] padded to :data:`N_BREAKPOINTS` by repeating the
    breaking point (where the profile is zero), law 0 the collision, 1 a
    cohesive profile. Two kinds join with the weaker of their laws."""
    r0 = a.radius + b.radius
    k = min(a.stiffness, b.stiffness)
    z = min(a.damping, b.damping)
    mu = min(a.friction, b.friction)
    gt = min(a.tangential_damping, b.tangential_damping)
    kt = min(a.tangential_stiffness, b.tangential_stiffness)
    kinds = {a.law, b.law}
    if "collision" in kinds:
        dist, force, law = np.array([0.0, r0]), np.array([k * r0, 0.0]), 0
    else:
        f_c = min(a.cohesion_force, b.cohesion_force)
        gap = min(a.break_gap, b.break_gap)
        if kinds == {"two_minima"}:
            dist, force = laws.two_minima_profile(
                r0 - min(a.compact_gap, b.compact_gap), r0, k,
                min(a.compact_force, b.compact_force), f_c, r0 + gap)
        else:
            dist, force = laws.one_minimum_profile(r0, k, f_c, r0 + gap)
        law = 1
    pad = N_BREAKPOINTS - dist.shape[0]
    dist = np.concatenate([dist, np.full(pad, dist[-1])])
    force = np.concatenate([force, np.full(pad, force[-1])])
    return law, dist, force, k, z, mu, gt, kt


def max_slope(dist: np.ndarray, force: np.ndarray) -> float:
    """Steepest segment of a profile [N/m] (what limits the time step)."""
    dd = np.diff(dist)
    ok = dd > 0.0
    return float(np.max(np.abs(np.diff(force)[ok] / dd[ok])))
