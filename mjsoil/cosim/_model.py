"""What both couplers (the carpet's, :mod:`.coupler`, and the grains',
:mod:`.grain_coupler`) read from a MuJoCo model: which geoms touch the soil,
the model's ``<custom>`` settings, whether its integrator can be split around
the soil's forces, and a body's velocity at a point after ``mj_step1``."""
from __future__ import annotations

import fnmatch

import mujoco
import numpy as np

from .. import geometry as G
from .._numba import njit

__all__ = ["PRIMITIVES", "check_integrator", "custom", "select_geoms", "disable_floors",
           "point_velocity"]

#: the geom types the soil touches
PRIMITIVES = (G.SPHERE, G.CAPSULE, G.ELLIPSOID, G.CYLINDER, G.BOX)


def check_integrator(model) -> None:
    """The soil's forces go in between ``mj_step1`` and ``mj_step2``: RK4,
    which has no such split, is refused."""
    if model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4:
        raise ValueError("model.opt.integrator is RK4, which cannot be split into mj_step1/"
                         "mj_step2 around the soil forces: use implicitfast, implicit or Euler")


def select_geoms(model, rule, group):
    """Collidable primitive geoms of moving bodies, by name pattern (fnmatch)
    ``rule`` and geom group(s) ``group``; visual-only geoms (contype =
    conaffinity = 0) only when a rule or group asks for them."""
    ids = []
    for g in range(model.ngeom):
        if model.geom_type[g] not in PRIMITIVES:
            continue
        b = model.geom_bodyid[g]
        if b == 0 or model.body_weldid[b] == 0:
            continue                         # static: part of the world
        if model.geom_contype[g] == 0 and model.geom_conaffinity[g] == 0 and rule is None \
                and group is None:
            continue                         # visual only: touches nothing
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
        if rule is not None and not fnmatch.fnmatch(name, rule):
            continue
        if group is not None and model.geom_group[g] not in np.atleast_1d(group):
            continue
        ids.append(g)
    return ids


def custom(model, key):
    """A ``<custom>`` text or numeric field of the model, or None."""
    for i in range(model.ntext):
        if mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_TEXT, i) == key:
            adr = model.text_adr[i]
            return bytes(model.text_data[adr:adr + model.text_size[i]]).split(b"\0")[0].decode()
    for i in range(model.nnumeric):
        if mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_NUMERIC, i) == key:
            adr = model.numeric_adr[i]
            vals = model.numeric_data[adr:adr + model.numeric_size[i]]
            return float(vals[0]) if len(vals) == 1 else tuple(float(a) for a in vals)
    return None


def disable_floors(model) -> list[str]:
    """The soil is the ground: the world's planes and height fields stop
    colliding (contype = conaffinity = 0). Returns their names."""
    disabled = []
    for g in range(model.ngeom):
        if model.geom_bodyid[g] == 0 and int(model.geom_type[g]) in (
                int(mujoco.mjtGeom.mjGEOM_PLANE), int(mujoco.mjtGeom.mjGEOM_HFIELD)):
            if model.geom_contype[g] or model.geom_conaffinity[g]:
                model.geom_contype[g] = 0
                model.geom_conaffinity[g] = 0
                disabled.append(mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}")
    return disabled


@njit(inline="always")
def point_velocity(cvel, subtree_com, b, r, px, py, pz):
    """(linear velocity [m/s] at world point p, angular velocity [rad/s]) of
    body ``b`` after ``mj_step1``: ``cvel`` is its spatial velocity (angular,
    linear) about the centre of mass of its tree, ``subtree_com[r]`` (r: the
    tree's root body)."""
    wx, wy, wz = cvel[b, 0], cvel[b, 1], cvel[b, 2]
    rx = px - subtree_com[r, 0]
    ry = py - subtree_com[r, 1]
    rz = pz - subtree_com[r, 2]
    return (cvel[b, 3] + wy * rz - wz * ry, cvel[b, 4] + wz * rx - wx * rz,
            cvel[b, 5] + wx * ry - wy * rx, wx, wy, wz)
