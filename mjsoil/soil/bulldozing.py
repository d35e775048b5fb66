"""Bulldozing: the soil a body pushes aside and ahead of it (issue #11 item 3).

Without it the carpet takes all of a body's sinkage as compaction: a rut has
vertical walls and no berm. Real loose soil is compacted only until its
column is dense; what sinks beyond that is pushed out of the way and heaps
up beside and ahead of the body, in berms that slump to the soil's angle of
repose.

The split between compaction and displacement follows from conservation of
mass in the soil column under a contact. A column of depth ``d`` [m] and
bulk density ``ρ`` [kg/m³] can be compacted at most to the dense packing
density ``ρ_max``: its mass ``ρ d`` then fills ``ρ d / ρ_max``, so it takes
a plastic compaction of at most

    z_c = d (1 - ρ / ρ_max)        (0 where ρ >= ρ_max: an incompressible soil)

and every further metre of plastic sinkage is displaced material (the
incompressible part): a column displaces ``max(0, S - z_c)`` in all, ``S``
its plastic compaction. Where that falls back (the carpet's tension
cut-off lifts a column: heave), the volume is owed back and paid from the
next displacement, so the berms hold ``Σ max(0, S - z_c) A`` at all times
but for what is owed. Material carried away by shear slip (the carpet's
excavation, ``dig`` per metre of slip) stays the carpet's own model, not
relocated: moving it into the berm ahead of a heavy wheel fed a runaway (a
3.4 kN wheel on LETE sand: soil masses at 42 m/s, sinkage 88 mm against 35
mm without bulldozing; 26 mm with bulldozing and the excavation left out)
-- the material ahead was run over, sheared and dug again. The column
depth ``d`` is the carpet's own soil depth above the substratum: it is the
depth the carpet compacts (its compaction capacity). Default ``ρ_max``:
quartz grains (2650 kg/m³) at random close packing (solid fraction 0.64),
1696 kg/m³ -- so dry and LETE sand (1600, 1650 kg/m³) compact 5.7 % and
2.7 % of their depth before they displace, snow (350) compacts almost
entirely, and wet clay and mud (1800, 1900, denser than that packing: no
air left to squeeze out, the undrained case) displace all their sinkage.

Where the displaced material goes: each physics step, the volume displaced
in a coupler's active domain is spread in equal heights over the domain's
free boundary of the contact -- the nodes out of contact beside a node in
contact, not lower than the displacing nodes' mean plastic level (so the
berm forms beside and ahead of a moving body, not in the rut behind it).
It then relaxes: where two neighbouring nodes out of contact differ in
plastic level by more than ``tan(α) Δx`` (``α`` the angle of repose, default
the soil's friction angle: a cohesionless heap stands at its friction
angle), half the excess flows from the higher to the lower, ``iterations``
sweeps per step -- but not into a body's footprint, the space the body
fills (a rut's walls slump behind a wheel, not under its rear arc, which
would carry it). Both moves keep the volume exactly.

The body that pushed the material did the work of moving it: lifting it
from the plastic level it left to the berm's mean level, and sliding it with
Coulomb friction (``tan α`` on its weight) the horizontal distance to the
berm's centroid, ``dW = ρ g A a (Δz + tan α L)`` per node of displaced
height ``a`` and cell area ``A``. The coupler charges it to the geom as a
force against its motion, ``F = -(dW/dt) v / |v|²`` (``|v|`` at least 1
cm/s, ``|F|`` at most the geom's contact force): the bulldozing part of a
towed wheel's motion resistance.

Shear transport (``shear_transport=True``, issue #11 item 2, slip
sinkage; off by default). A slipping or skidding body drags the soil it
touches: the carpet's surface nodes in contact move away from their anchors
(their in-plane displacement is the carpet's Janosi shear displacement), and
real soil moves with them in a shear band under the contact and is carried
along (excavated: the rut behind a slipping wheel deepens with slip;
Lyasko's empirical ``z_j/z_0 = (1+i)/(1-0.5i)`` summarises it). Each
physics step, a node in contact whose in-plane displacement grew in
magnitude by ``du`` passes the vertical height ``t_b |du| / dx`` (``dy``
along y) to its neighbour on the side it moved to: the band's volume
``t_b |du| dy`` crossed the cell face. Inside a run of dragged nodes each
passes on what it gets; what leaves the contact lands on the first node
that way outside every body's footprint (thrown out behind a slipping
wheel, not heaped under its rear arc, which it would lift and push). The
rest levels move (``E``), the nodes follow through their anchors: moving
the nodes with the material instead made the contact flicker (0.1 mm a
step at 1 cm cells, as much as the contact's penetration), and each lost
contact reset the rim's stick: the wheel lost 40 % of its torque. A node
out of contact moves nothing (the anchor's elastic recovery behind a body
carries no soil), nor one springing back towards its anchor, nor a body
that presses without dragging. Volume is moved, never made. The band's
thickness ``t_b`` defaults to the soil's Janosi modulus ``K`` (dry sand 25
mm): a modelling choice, not a derived value -- the shear displacement at
which the soil mobilises its strength, taken as the depth that moves with
the contact. Measured (single-wheel rig of :mod:`mjsoil.validation.wheel`,
dry sand, 0.6 m runs; "off": the same rig without it, 1 m runs): towed,
sinkage 22.0 mm and resistance 36.9 N (off 22.2 mm, 36.0 N); driven at
slip 0.1 / 0.3 / 0.6 the sinkage is 23.7 / 34.1 / 76.8 mm (off 23.3 / 27.5
/ 39.0; Wong-Reece 32.5 / 34.2 / 38.2) and DP/W 0.068 / 0.266 / 0.115 (off
0.046 / 0.191 / 0.343; Wong-Reece -0.048 / 0.068 / 0.135). The rut deepens
with slip (without the transport it already grows by 17 mm from slip 0 to
0.6, Wong-Reece's by 10), but the material leaves where the drag speeds
up, at the front of the contact, so the pressure moves back towards the
bottom, not forward as in Wong-Reece, and the resistance does not follow
the sinkage: not a fix for the drawbar pull (see the report of issue #11).

Chrono SCM has the same idea (a flow factor on the plastic sinkage,
boundary raise, erosion to an angle, a number of erosion iterations); here
the flow is not a free factor but the displaced share above, and the
berm's material enters the carpet as stress-free soil (rest level raised,
neighbour links at rest), so the soil's energy balance is untouched.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import _validate as v
from . import _bulldozing_kernel as K

#: [kg/m³] grain density of quartz, the mineral of most sands
GRAIN_DENSITY = 2650.0
#: solid volume fraction of a random close packing of grains
DENSE_SOLID_FRACTION = 0.64
#: [kg/m³] default dense packing density: quartz at random close packing
DENSE_DENSITY = GRAIN_DENSITY * DENSE_SOLID_FRACTION

#: the kernel, callable from other numba functions (the coupler):
#: ``bulldoze_region(cs, rest_top, j0, j1, i0, i1, shadow, bs)``
bulldoze_region = K.bulldoze_region


@dataclass(frozen=True)
class BulldozingParams:
    """How displaced soil is handled (all optional; None = from the soil).

    ``dense_density`` [kg/m³]: the density the soil compacts to at most
    (default :data:`DENSE_DENSITY`); ``repose_angle`` [deg] in (0, 90): the
    slope berms and rut walls relax to (default the soil's friction angle);
    ``iterations``: relaxation sweeps per physics step (>= 0; default 1: a
    body crosses a cell in tens of steps, and on the towed wheel of
    :mod:`mjsoil.validation.bulldozing` 1 and 3 sweeps give the same berm
    height within 0.3 % and the same resistance within 0.01 %).
    ``displace``: move compaction past the capacity to berms (default
    True; False keeps only the shear transport and the relaxation).
    ``shear_transport``: a body carries the soil it drags along its contact
    in a shear band (slip sinkage; default False, see the module's notes);
    ``shear_band`` [m] > 0: the band's thickness (default None: the soil's
    Janosi modulus ``janosi_k``).
    """

    dense_density: float | None = None
    repose_angle: float | None = None
    iterations: int = 1
    displace: bool = True
    shear_transport: bool = False
    shear_band: float | None = None

    def __post_init__(self):
        if self.shear_band is not None:
            v.positive("shear_band", self.shear_band, "m")
        if self.dense_density is not None:
            v.positive("dense_density", self.dense_density, "kg/m^3")
        if self.repose_angle is not None:
            v.in_range("repose_angle", self.repose_angle, 0.0, 90.0, "deg", lo_open=True,
                       hi_open=True)
        v.positive_int("iterations", self.iterations, minimum=0)


def params_from(value) -> BulldozingParams | None:
    """The :class:`BulldozingParams` an ``attach(bulldozing=...)`` value
    means: False/None/0 -> None (off); True/1 -> defaults; a dict of fields;
    a :class:`BulldozingParams`."""
    if value is None or value is False:
        return None
    if isinstance(value, BulldozingParams):
        return value
    if isinstance(value, dict):
        try:
            return BulldozingParams(**value)
        except TypeError as e:
            raise ValueError(f"bulldozing = {value!r} is invalid: {e}; valid keys are "
                             f"dense_density, repose_angle, iterations, displace, shear_transport, "
                             f"shear_band") from None
    if value is True:
        return BulldozingParams()
    if isinstance(value, (int, float, np.integer, np.floating)) and value in (0, 1):
        return BulldozingParams() if value == 1 else None
    raise ValueError(f"bulldozing = {value!r} is invalid: valid values are True/False (or 1/0 "
                     f"from the MJCF field mjsoil/bulldozing), a dict of BulldozingParams "
                     f"fields or a BulldozingParams")


def compaction_capacity(bulk_density: float, depth, dense_density: float = DENSE_DENSITY):
    """Plastic compaction [m] a soil column of ``depth`` [m] takes before it
    displaces: ``depth (1 - ρ / ρ_max)``, 0 where ``ρ >= ρ_max``."""
    frac = max(0.0, 1.0 - bulk_density / dense_density)
    return np.asarray(depth, dtype=float) * frac


class Bulldozing:
    """Bulldozing state and constants for one carpet (see the module's
    notes). Made by the coupler (``attach(..., bulldozing=True)``); its
    kernel runs once per physics step on each active domain.

    ``zc`` (ny, nx): each column's compaction capacity [m]; ``seen_s``
    (ny, nx): its total compaction [m] when last visited; ``added`` (ny, nx):
    the vertical height [m] of material bulldozing added to each node (< 0:
    took away); ``totals``: :attr:`displaced_volume` [m³] (moved to berms),
    :attr:`kept_volume` (past the capacity, but with no free surface
    beside the contact to take it: left as compaction),
    :attr:`eroded_volume` (moved by the repose relaxation), :attr:`work` [J]
    (the bodies' work moving it), :attr:`owed_volume` [m³] (<= 0, see the
    module's notes).
    """

    def __init__(self, carpet, params: BulldozingParams | None = None, n_geoms: int = 0):
        self.params = params = params if params is not None else BulldozingParams()
        cm = carpet.model
        sp = cm.params
        self.dense_density = (DENSE_DENSITY if params.dense_density is None
                              else float(params.dense_density))
        self.repose_angle = (float(sp.friction_angle) if params.repose_angle is None
                             else float(params.repose_angle))
        if not 0.0 < self.repose_angle < 90.0:
            raise ValueError(f"repose_angle = {self.repose_angle!r} deg (the soil's friction "
                             f"angle) is invalid for bulldozing: valid range is (0, 90) deg")
        self.displaced_fraction_of_depth = max(0.0, 1.0 - sp.bulk_density / self.dense_density)
        depth = cm.capacity.sum(axis=0)
        shp = (cm.ny, cm.nx)
        self.zc = np.ascontiguousarray(compaction_capacity(sp.bulk_density, depth,
                                                           self.dense_density))
        self.seen_s = np.zeros(shp)
        self.added = np.zeros(shp)
        self.level = np.zeros(shp)
        self.disp = np.zeros(shp)
        #: (G,) work [J] of each coupled geom on the soil it displaced, this step
        self.gwork = np.zeros(int(n_geoms))
        self.bpar = np.zeros(K.N_BPAR)
        self.bpar[K.B_TAN] = math.tan(math.radians(self.repose_angle))
        self.bpar[K.B_ITER] = params.iterations
        self.bpar[K.B_AREA] = cm.cell_area
        self.bpar[K.B_DX] = cm.dx
        self.bpar[K.B_DY] = cm.dy if cm.dims == 3 else -1.0
        self.bpar[K.B_RHOG] = sp.bulk_density * cm.gravity
        self.bpar[K.B_DISPLACE] = 1.0 if params.displace else 0.0
        #: [m] thickness of the shear band a body drags (0: no shear transport)
        self.shear_band = 0.0 if not params.shear_transport else (
            float(sp.janosi_k) if params.shear_band is None else float(params.shear_band))
        self.bpar[K.B_BAND] = self.shear_band
        #: (ny, nx) the surface nodes' in-plane displacements u_x, u_y [m] at
        #: the last call (the shear transport's increments)
        self.seen_x = np.zeros(shp)
        self.seen_y = np.zeros(shp)
        self.totals = np.zeros(K.N_BACC)
        self._carpet = carpet
        self.sync()

    def args(self) -> tuple:
        """The kernel's ``bs`` tuple (views, not copies)."""
        return (self.zc, self.seen_s, self.added, self.level, self.disp, self.bpar,
                self.totals, self.gwork, self.seen_x, self.seen_y)

    def sync(self) -> None:
        """Take the carpet's present compaction as seen (after a restore:
        none of it is displaced again; ``added`` is not restored with a
        carpet snapshot)."""
        self.seen_s[...] = self._carpet.state.S.sum(axis=0)
        self.seen_x[...] = self._carpet.state.u[0, -1]
        self.seen_y[...] = self._carpet.state.u[1, -1]

    def reset(self) -> None:
        """Totals and ``added`` at zero, the carpet's state taken as seen."""
        self.totals[:] = 0.0
        self.added[:] = 0.0
        self.sync()

    def apply(self, j0=0, j1=None, i0=0, i1=None) -> None:
        """Run the kernel on rows ``j0:j1``, columns ``i0:i1`` (default the
        whole carpet): for a carpet stepped without the coupler."""
        cm = self._carpet.model
        j1 = cm.ny if j1 is None else j1
        i1 = cm.nx if i1 is None else i1
        bulldoze_region(self._carpet.kernel_args(), np.ascontiguousarray(cm.rest_z[-1]),
                        int(j0), int(j1), int(i0), int(i1), np.zeros((0, 4), np.int64),
                        np.full((cm.ny, cm.nx), -1, np.int64), self.args())

    displaced_volume = property(lambda self: float(self.totals[K.A_DISPLACED]),
                                doc="volume [m³] moved to berms so far")
    kept_volume = property(lambda self: float(self.totals[K.A_KEPT]),
                           doc="volume [m³] past the capacity left as compaction (no free "
                               "boundary beside the contact)")
    owed_volume = property(lambda self: float(self.totals[K.A_DEBT]),
                           doc="volume [m³] (<= 0) taken back by heave, not yet paid")
    work = property(lambda self: float(self.totals[K.A_WORK]),
                    doc="work [J] the bodies did moving the displaced soil so far")
    eroded_volume = property(lambda self: float(self.totals[K.A_ERODED]),
                             doc="volume [m³] moved by the repose relaxation so far")
    sheared_volume = property(lambda self: float(self.totals[K.A_SHEARED]),
                              doc="volume [m³] the shear transport moved between neighbouring "
                                  "nodes so far (summed over every hop)")

    def berm_volume(self) -> float:
        """Volume [m³] bulldozing has added to the carpet's rest level, net
        (``Σ added × area``: berms, less what the relaxation moved into ruts
        from their walls, which is the same volume taken and given). It
        equals the displaced volume ``Σ max(0, S - z_c) A`` of the
        compaction field, less :attr:`kept_volume` and :attr:`owed_volume`."""
        return float(self.added.sum() * self._carpet.model.cell_area)
