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
- ``agglomerate_2c`` (Fig. 2c): two agglomerates mixed half and half, radii
  2 mm and 3 mm, thresholds S = 0.1 d and S' = 0.25 d, the joint between them
  the weaker law;
- ``agglomerate_3`` (Fig. 3): the two-minimum profile, a loose state at
  contact with a weak, soft outer well and a compressed state 0.15 d inside
  contact with a well six times deeper.

The agglomerates use the history-free tangential law (their cohesion holds
them; the ball test in ``docs/agglomerates.md`` was measured so).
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
        return (_grain(COHESION, radius=r, break_ratio=0.1),
                _grain(COHESION, radius=r, break_ratio=0.25, scale=1.5)), (0.5, 0.5)
    return (_grain(0.5 * COHESION, radius=r, law="two_minima", break_ratio=0.25,
                   compact_ratio=0.15, compact_cohesion=6.0),), (1.0,)


def names() -> list[str]:
    return ["sand", "agglomerate_2b", "agglomerate_2c", "agglomerate_3"]


class _Presets(types.ModuleType):
    """The module, callable: ``mjsoil.grains.presets()`` lists the names."""

    def __call__(self) -> list[str]:
        return names()


sys.modules[__name__].__class__ = _Presets
