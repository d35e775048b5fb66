"""Vehicle designs: a rover's MJCF edited for a study (paper §5.3: "the
influence of various factors on the obstacle-climbing ability: mass
distribution, length and proportion, ground clearance, control").

:class:`Design` holds the factors, all in SI units and all optional (the
default is the rover as built); :func:`apply` returns the edited MJCF text,
made with :class:`mujoco.MjSpec` on the rover's own model, so any rover the
package reads (bundled or a user's, see :func:`mjsoil.vehicles.rovers.load_xml`)
can be edited:

================ ======================================================
factor           edit
================ ======================================================
payload          a point mass [kg] on the root body (no collision)
payload_x        its position [m] along the root body's x (+ forward):
                 the mass distribution front/rear
wheelbase        scale [-] of the wheels' x positions about the root
                 body's origin (each mount moved so that its wheels' mean
                 x scales): length and proportion
clearance        [m] added ground clearance: the wheels' mounts lowered
                 by it, the root body raised by it (wheels stay on the
                 ground at ``qpos0``)
wheel_radius     [m] each tyre cylinder's radius (the root raised by the
                 change, so the wheels stay on the ground)
wheel_width      [m] each tyre cylinder's full width
grousers         thin box grousers across each tyre (``load_xml``)
tires            ``"rigid"`` or ``"deformable"`` (``load_xml``)
tyre_stiffness   [N/m] a deformable tyre's radial spring per tread at
                 14 treads (default :data:`rovers.TYRE` ``stiffness``)
================ ======================================================

A wheel's mount is its ancestor that hangs from the root body (rover4's
strut, a marsokhod segment's axle); a wheel directly on the root body is
its own mount. Edited tyres are the wheels' cylinder geoms given by
:func:`rovers.info` (grousers are added after the edit, on the new rim).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import mujoco

from .. import _validate as v
from . import rovers as _rovers

__all__ = ["Design", "FACTORS", "apply"]


@dataclass(frozen=True)
class Design:
    """The design factors of a study (see the module docstring). ``None``
    and the defaults leave the rover as built."""

    payload: float = 0.0
    payload_x: float = 0.0
    wheelbase: float = 1.0
    clearance: float = 0.0
    wheel_radius: float | None = None
    wheel_width: float | None = None
    grousers: bool = False
    tires: str = "rigid"
    tyre_stiffness: float | None = None

    def __post_init__(self):
        v.nonnegative("payload", self.payload, "kg")
        v.finite("payload_x", self.payload_x)
        v.in_range("wheelbase", self.wheelbase, 0.2, 5.0)
        v.in_range("clearance", self.clearance, -0.5, 0.5, "m")
        if self.wheel_radius is not None:
            v.in_range("wheel_radius", self.wheel_radius, 0.01, 2.0, "m")
        if self.wheel_width is not None:
            v.in_range("wheel_width", self.wheel_width, 0.005, 2.0, "m")
        if not isinstance(self.grousers, bool):
            raise ValueError(f"grousers = {self.grousers!r} is invalid: must be True or False")
        v.choice("tires", self.tires, ("rigid", "deformable"))
        if self.tyre_stiffness is not None:
            v.positive("tyre_stiffness", self.tyre_stiffness, "N/m")
            if self.tires != "deformable":
                raise ValueError(f"tyre_stiffness = {self.tyre_stiffness!r} N/m needs "
                                 f"tires='deformable' (got tires={self.tires!r})")

    def replace(self, **changes) -> "Design":
        return dataclasses.replace(self, **changes)


#: names of the factors, as a study file spells them
FACTORS = tuple(f.name for f in dataclasses.fields(Design))


def _mount(model: mujoco.MjModel, body: int, root: int) -> int:
    """The ancestor of ``body`` whose parent is the root body (or ``body``)."""
    b = body
    while int(model.body_parentid[b]) != root:
        b = int(model.body_parentid[b])
        if b == 0:
            raise ValueError(f"wheel body {body} does not hang from the rover's root body")
    return b


def _name(model, obj, i) -> str:
    return mujoco.mj_id2name(model, obj, i) or ""


def apply(rover, design: Design | None = None) -> str:
    """MJCF text of ``rover`` (a bundled name, a path or MJCF text) edited
    by ``design`` (a :class:`Design`; None = as built)."""
    design = design or Design()
    if not isinstance(design, Design):
        raise ValueError(f"design must be a mjsoil.vehicles.design.Design, got "
                         f"{type(design).__name__}")
    xml = _rovers.load_xml(rover)
    spec = mujoco.MjSpec.from_string(xml)
    model = spec.compile()
    info = _rovers.info(model)
    root = info.root_body_id
    body = lambda i: spec.body(_name(model, mujoco.mjtObj.mjOBJ_BODY, i))  # noqa: E731
    for b in info.wheel_body_ids:
        if not _name(model, mujoco.mjtObj.mjOBJ_BODY, b):
            raise ValueError(f"wheel body {b} has no name: a design edits named bodies only")
    lift = design.clearance
    # each mount moves along x so that its wheels' mean x (root frame) scales
    wheels_x: dict[int, list[float]] = {}
    for b, p in zip(info.wheel_body_ids, info.wheel_pos):
        wheels_x.setdefault(_mount(model, b, root) if b != root else b, []).append(p[0])
    for m, xs in sorted(wheels_x.items()):
        if m == root:
            if design.wheelbase != 1.0 or design.clearance != 0.0:
                raise ValueError("a wheel sits on the rover's root body: wheelbase and "
                                 "clearance edits need wheels on bodies of their own")
            continue
        sb = body(m)
        pos = sb.pos.copy()
        pos[0] += (design.wheelbase - 1.0) * sum(xs) / len(xs)
        pos[2] -= design.clearance
        sb.pos = pos
    if design.wheel_radius is not None or design.wheel_width is not None:
        tyres = 0
        for gs in info.wheel_geom_ids:
            for g in gs:
                if int(model.geom_type[g]) != int(mujoco.mjtGeom.mjGEOM_CYLINDER):
                    continue
                gname = _name(model, mujoco.mjtObj.mjOBJ_GEOM, g)
                if not gname:
                    raise ValueError(f"tyre geom {g} has no name: a design edits named geoms only")
                sg = spec.geom(gname)
                if not math.isnan(sg.fromto[0]):
                    raise ValueError(f"tyre geom {gname!r} is given by fromto: give it pos, "
                                     f"size and an axis to edit its radius or width")
                size = sg.size.copy()
                if design.wheel_radius is not None:
                    size[0] = design.wheel_radius
                if design.wheel_width is not None:
                    size[1] = 0.5 * design.wheel_width
                sg.size = size
                tyres += 1
        if tyres == 0:
            raise ValueError("the rover's wheels have no cylinder tyre to resize")
        if design.wheel_radius is not None:
            lift += design.wheel_radius - info.wheel_radius
    rb = body(root)
    pos = rb.pos.copy()
    pos[2] += lift
    rb.pos = pos
    if design.payload > 0:
        g = rb.add_geom()
        g.name = "payload"
        g.type = mujoco.mjtGeom.mjGEOM_SPHERE
        g.size = [0.03, 0.0, 0.0]
        g.pos = [design.payload_x, 0.0, 0.0]
        g.mass = design.payload
        g.contype = 0
        g.conaffinity = 0
        g.group = 2
    edited = spec.to_xml()
    if design.grousers or design.tires != "rigid":
        edited = _rovers.load_xml(edited, grousers=design.grousers, tires=design.tires,
                                  tyre_stiffness=design.tyre_stiffness)
    return edited
