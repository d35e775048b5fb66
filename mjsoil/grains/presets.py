"""Grain presets: a cohesionless sand and the three agglomerates of the
paper's ball experiment (§4.2), each ``(kinds, fractions)`` for
:class:`mjsoil.grains.Agglomerate`.

All are built by :meth:`GrainParams.from_material` from a grain size,
density, cohesion and friction angle (quartz grains, 2650 kg/m^3, 2 mm
radius: coarse sand scaled up so that a bed of a few hundred grains is a few
centimetres deep):

- ``sand``: cohesionless, its heap's angle of repose 32 deg (dry sand:
  30-35 deg), with the tangential spring (stiction) that holds a slope; its
  contact friction mu = 0.2995 comes from the measured repose table
  (``GrainParams.from_material(..., friction="repose")``), not tan 32 deg =
  0.62, whose heap stands near vertical (the grains cannot roll);
- ``agglomerate_2b`` (Fig. 2b): every pair the same one-minimum cohesion;
- ``agglomerate_2c`` (Fig. 2c, the paper's "sandy soil"): two agglomerates
  mixed half and half, radii 2 mm and 3 mm, thresholds S = 0.25 d and
  S' = 0.5 d, the joint between them the weaker law (S). The mixed sizes pack
  as a random, loose bed, with none of the crystal's rigid network of bonds;
  what lets it spring back under a light ball is what holds sand: the
  tangential spring (stiction, 2/7 of the normal stiffness, as ``sand``) at
  its compressed contacts, contacts five times softer than the other
  presets' (0.05 d of overlap at the bottom of a 0.1 m bed instead of 0.01 d:
  a light ball's penetration is stored in the contacts, not in grains
  slipping) and bonds that fade out over a quarter of a diameter (the same
  well, a gentler fall to the threshold). Measured in the ball test (2D, 4
  pours): mean plasticity 0.19 (0.08-0.47), against 0.69 (0.24-1.17) with
  S = 0.1 d, S' = 0.25 d, no stiction and the stiff contacts;
- ``agglomerate_3`` (Fig. 3): the two-minimum profile, a loose state at
  contact with a weak outer well (half the cohesion) and a compressed state
  0.05 d inside contact with a well six times deeper ("once compressed, the
  grains offer a higher cohesion"). The barrier between the two states,
  k gap/4 = 0.031 N for gap = 0.05 d, sets the fragility: above the bed's own
  weight on its bottom contacts (the settled bed has no compressed pair),
  below what a light ball puts on the grains under it (0.06 N in the 2D ball
  test compresses pairs, and they stay: a permanent dent). With gap = 0.15 d
  (0.094 N) the first pairs were compressed at 0.342 N, a quarter of the
  sinking load, and every lighter load was elastic.

``agglomerate_2b`` and ``agglomerate_3`` use the history-free tangential law
(their cohesion holds them; the ball test in ``docs/agglomerates.md`` was
measured so).
"""
from __future__ import annotations

import sys
import types

from .. import _validate as v
from .params import GrainParams

RADIUS = 0.002          # [m]
DENSITY = 2650.0        # [kg/m^3]
#: cohesion [Pa] of the agglomerates (Rumpf: cohesion_force = c d^2)
COHESION = 2000.0
#: tangential to normal contact stiffness of the sand (elastic spheres: 2/7)
STICK = 2.0 / 7.0
#: angle of repose [deg] the sand's heap is calibrated to (dry sand: 30-35)
SAND_REPOSE = 32.0
#: the mixed agglomerate (Fig. 2c; tangential spring STICK, as the sand's):
#: thresholds S, S' [fraction of each kind's diameter] of its two kinds (the
#: joint between them the weaker, S), and the overlap [fraction of a diameter]
#: its contacts reach at the bottom of a 0.1 m bed
#: (:meth:`GrainParams.from_material`; the other presets: 0.01)
MIX_BREAK = (0.25, 0.5)
MIX_OVERLAP = 0.05
#: the two-minimum agglomerate (Fig. 3): its compressed state's distance
#: inside contact [fraction of a diameter]
COMPACT_RATIO = 0.05


def _grain(cohesion, phi=30.0, radius=RADIUS, **kw):
    return GrainParams.from_material(radius * kw.pop("scale", 1.0), DENSITY, cohesion, phi, **kw)


def get(name: str, radius: float = RADIUS):
    """``(kinds, fractions)`` of the preset ``name`` with grains of
    ``radius`` [m] (default :data:`RADIUS`; the mixed preset's second kind
    is 1.5 times larger). Stiffness and cohesion force follow the radius
    through :meth:`GrainParams.from_material` (the same cohesion [Pa] and
    friction angle at every size)."""
    v.choice("grain preset", name, names())
    r = v.positive("grain_radius", radius, "m")
    if name == "sand":
        return (_grain(0.0, SAND_REPOSE, r, stick_ratio=STICK, friction="repose"),), (1.0,)
    if name == "agglomerate_2b":
        return (_grain(COHESION, radius=r),), (1.0,)
    if name == "agglomerate_2c":
        mix = dict(max_overlap=MIX_OVERLAP, stick_ratio=STICK)
        return (_grain(COHESION, radius=r, break_ratio=MIX_BREAK[0], **mix),
                _grain(COHESION, radius=r, break_ratio=MIX_BREAK[1], scale=1.5, **mix)), (0.5, 0.5)
    return (_grain(0.5 * COHESION, radius=r, law="two_minima", break_ratio=0.25,
                   compact_ratio=COMPACT_RATIO, compact_cohesion=6.0),), (1.0,)


def names() -> list[str]:
    return ["sand", "agglomerate_2b", "agglomerate_2c", "agglomerate_3"]


class _Presets(types.ModuleType):
    """The module, callable: ``mjsoil.grains.presets()`` lists the names."""

    def __call__(self) -> list[str]:
        return names()


sys.modules[__name__].__class__ = _Presets
