"""Bundled rovers (MJCF) and the options generated from them.

Three vehicles ship in the top-level ``assets/`` (installed as ``mjsoil/assets``) (SI units, ``timestep 0.002``,
``implicitfast``, no floor: the soil or a scene builder is the ground):

=========== ========================================= ====== ===================================
rover       layout                                    mass   actuators (ctrl in [-1, 1])
=========== ========================================= ====== ===================================
rover4      4 wheels on sprung slide struts           50 kg  drive_fl/fr/rl/rr, gear 30 N m,
            (k 4000 N/m, c 180 N s/m, +-5 cm);               no-load 6 rad/s (0.96 m/s);
            1.02 x 0.70 m, wheelbase 0.70, track             skid steering
            0.60, wheel r 0.16 m, width 0.10 m
marsokhod   6 wheels on 3 segments (Mars-96           72 kg  drive_fl..rr, gear 20 N m,
            Marsokhod testbed), each coupling =              no-load 4 rad/s (0.6 m/s);
            prismatic x + pitch hinge; 1.20 x 0.80           seg_ext_1/2 (+-0.08 m),
            m, wheelbase 0.90, track 0.60, wheel             seg_pitch_1/2 (+-0.6 rad):
            r 0.15 m, width 0.20 m                           normalised position servos
climber2d   planar (slide x, slide z, hinge y root);  30 kg  drive_r/m/f, gear 20 N m,
            3 drum wheels, rear segment (2 wheels)           no-load 5 rad/s (0.65 m/s);
            + front segment (1 wheel), wheelbase             seg_ext_1 (+-0.08 m),
            0.74 m, wheel r 0.13 m, width 0.30 m             seg_pitch_1 (+-0.6 rad)
=========== ========================================= ====== ===================================

Every wheel motor is a DC motor: ``ctrl * gear`` is the stall torque, and the
spin joint's damping (5, 5 and 4 N m s/rad) is its back-EMF line, which caps
the no-load wheel speed at ``gear / damping``. The XML comment at the top of
each file lists every dimension and mass and why it was chosen.

Conventions that the soil coupler and the controllers rely on:

* wheel bodies are listed, in a fixed order, by ``<custom><text name="mjsoil/wheels">``;
  the spin hinge is the wheel body's hinge joint (axis = the body's local y);
* every wheel geom's name starts with its wheel body's name and contains
  ``wheel``; wheel geoms are in class ``wheel`` and in geom group 1 (grousers,
  treads and tyre rims generated here too); chassis parts are in groups 0/2;
* drive actuators are named ``drive_*``; body-joint actuators ``seg_ext_*``
  (+ = longer body) and ``seg_pitch_*`` (+ = lift the outer segment);
* rover geoms have ``contype=2, conaffinity=1``: they touch world geoms of the
  default class (floor, obstacles) but never each other;
* the camera ``track`` (trackcom, behind and above) and a tracking light.

Options generated from the XML (``load_xml``): ``grousers`` adds thin box
grousers on each wheel; ``tires="deformable"`` replaces each rigid tyre by a
hub and a ring of tread bodies on sprung radial slides (the paper's deformable
tyres, Sec. 5.3); ``floor`` and ``obstacles`` add rigid world geoms.
"""
from __future__ import annotations

import math
import pathlib
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Iterable, Mapping, Sequence

import mujoco
import numpy as np

from .. import _validate as _v

__all__ = [
    "ASSETS", "RoverInfo", "names", "path", "load_xml", "load_model", "info",
    "geom_support", "lowest_point", "TYRE", "GROUSER",
]

def _assets() -> pathlib.Path:
    """The MJCF folder: ``mjsoil/assets`` in an installed wheel, the top-level
    ``assets/`` in a source checkout (an editable install)."""
    here = pathlib.Path(__file__).resolve().parent
    for d in (here.parent / "assets", here.parent.parent / "assets"):
        if (d / "rover4.xml").is_file():
            return d
    raise FileNotFoundError(f"mjsoil's MJCF assets are missing (looked in {here.parent / 'assets'} "
                            f"and {here.parent.parent / 'assets'}): reinstall mjsoil")


ASSETS = _assets()
_BUNDLED = ("rover4", "marsokhod", "climber2d")
_TIRES = ("rigid", "deformable")

# Grousers: steel plates 10 mm tall (proud of the tyre), 5 mm thick, embedded
# 5 mm into the tyre, spanning the wheel width; aluminium, 2700 kg/m^3.
GROUSER = MappingProxyType(dict(height=0.010, thickness=0.005, embed=0.005, density=2700.0))

# Deformable tyre (per wheel): a ring of K tread blocks on radial slides.
#  thickness    radial thickness of a tread block [m]
#  travel       radial compression stroke before the hub bottoms out [m]
#               (capped at 0.2 R for small wheels)
#  rebound      radial extension stroke [m]
#  stiffness    radial spring per tread at K = 14 [N/m]; scaled by 14/K so the
#               tyre's load-deflection curve does not depend on K (the number
#               of treads in the contact patch grows with K). About 8 mm static
#               deflection for the bundled rovers' 110-150 N wheel loads.
#  damping_ratio of each tread's spring-mass oscillator
#  hub_fraction share of the tyre mass kept on the hub (rim + hub); the rest is
#               shared by the treads
TYRE = MappingProxyType(dict(thickness=0.020, travel=0.030, rebound=0.010, stiffness=8000.0,
                             damping_ratio=0.3, hub_fraction=0.4))


# --------------------------------------------------------------------------- files
def names() -> list[str]:
    """Names of the bundled rovers."""
    return list(_BUNDLED)


def path(name: str) -> pathlib.Path:
    """Path to a bundled rover's MJCF file."""
    if name not in _BUNDLED:
        raise ValueError(f"unknown rover {name!r}; valid names: {', '.join(_BUNDLED)}")
    return ASSETS / f"{name}.xml"


def _resolve(name_or_path: Any) -> tuple[str, pathlib.Path | None]:
    """MJCF text and the directory its relative file names refer to."""
    if isinstance(name_or_path, str) and name_or_path in _BUNDLED:
        p = path(name_or_path)
        return p.read_text(), p.parent
    if isinstance(name_or_path, str) and name_or_path.lstrip().startswith("<"):
        return name_or_path, None
    if not isinstance(name_or_path, (str, pathlib.Path)):
        raise ValueError(f"name_or_path must be a rover name ({', '.join(_BUNDLED)}) "
                         f"or a path to an MJCF file, got {name_or_path!r}")
    p = pathlib.Path(name_or_path).expanduser()
    if not p.is_file():
        raise ValueError(f"name_or_path {str(name_or_path)!r} is neither a bundled rover "
                         f"({', '.join(_BUNDLED)}) nor an existing MJCF file")
    return p.read_text(), p.resolve().parent


def _parse(text: str) -> ET.Element:
    parser = ET.XMLParser(target=ET.TreeBuilder(insert_comments=True))
    try:
        return ET.fromstring(text, parser=parser)
    except ET.ParseError as e:
        raise ValueError(f"name_or_path: the MJCF is not valid XML: {e}") from None


def _expand_includes(root: ET.Element, base: pathlib.Path | None, depth: int = 0) -> None:
    """Inline ``<include file=...>`` (from_xml_string cannot resolve them)."""
    if depth > 16:
        raise ValueError("name_or_path: <include> nested more than 16 levels")
    for parent in list(root.iter()):
        for i, child in enumerate(list(parent)):
            if child.tag != "include":
                continue
            f = pathlib.Path(child.get("file", ""))
            if not f.is_absolute():
                if base is None:
                    raise ValueError("name_or_path: <include> with a relative file needs "
                                     "the model to be given as a path")
                f = base / f
            sub = _parse(f.read_text())
            _expand_includes(sub, f.parent, depth + 1)
            idx = list(parent).index(child)
            parent.remove(child)
            for j, el in enumerate(list(sub) if sub.tag == "mujoco" else [sub]):
                parent.insert(idx + j, el)


def _absolute_dirs(root: ET.Element, base: pathlib.Path | None) -> None:
    """Make mesh/texture/asset directories absolute so the string compiles anywhere."""
    if base is None:
        return
    comp = root.find("compiler")
    if comp is None:
        comp = ET.Element("compiler")
        root.insert(0, comp)
    for key in ("meshdir", "texturedir", "assetdir"):
        v = comp.get(key)
        if v is not None and not pathlib.Path(v).is_absolute():
            comp.set(key, str((base / v).resolve()))
    if comp.get("assetdir") is None:
        comp.set("assetdir", str(base))


# --------------------------------------------------------------------- XML helpers
def _fmt(*v: float) -> str:
    return " ".join(f"{float(x):.6g}" for x in v)


def _compile(root: ET.Element) -> mujoco.MjModel:
    try:
        return mujoco.MjModel.from_xml_string(ET.tostring(root, encoding="unicode"))
    except ValueError as e:
        raise ValueError(f"name_or_path: MuJoCo could not compile the model: {e}") from None


def _text_field(model: mujoco.MjModel, key: str) -> str | None:
    tid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TEXT, key)
    if tid < 0:
        return None
    adr, size = int(model.text_adr[tid]), int(model.text_size[tid])
    return bytes(model.text_data[adr:adr + size]).split(b"\0", 1)[0].decode()


def _name(model, obj, i) -> str:
    return mujoco.mj_id2name(model, obj, i) or ""


def _body_children(model) -> list[list[int]]:
    ch: list[list[int]] = [[] for _ in range(model.nbody)]
    for b in range(1, model.nbody):
        ch[int(model.body_parentid[b])].append(b)
    return ch


def _subtree(model, b: int) -> list[int]:
    ch = _body_children(model)
    out, stack = [], [b]
    while stack:
        x = stack.pop()
        out.append(x)
        stack.extend(reversed(ch[x]))
    return sorted(out)


def _wheel_bodies(model) -> list[int]:
    """Wheel body ids: from ``mjsoil/wheels`` or, for a user model, the bodies
    whose name contains ``wheel`` and which own a hinge joint (outermost only)."""
    listed = _text_field(model, "mjsoil/wheels")
    if listed:
        ids = []
        for n in listed.split():
            b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n)
            if b < 0:
                raise ValueError(f"mjsoil/wheels lists {n!r}, which is not a body of the model")
            ids.append(b)
        return ids
    cand = []
    for b in range(1, model.nbody):
        if "wheel" not in _name(model, mujoco.mjtObj.mjOBJ_BODY, b).lower():
            continue
        j0, nj = int(model.body_jntadr[b]), int(model.body_jntnum[b])
        if any(model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE for j in range(j0, j0 + nj)):
            cand.append(b)
    cs = set(cand)

    def has_wheel_ancestor(b):
        p = int(model.body_parentid[b])
        while p > 0:
            if p in cs:
                return True
            p = int(model.body_parentid[p])
        return False

    return [b for b in cand if not has_wheel_ancestor(b)]


def _spin_joint(model, b: int) -> int:
    j0, nj = int(model.body_jntadr[b]), int(model.body_jntnum[b])
    for j in range(j0, j0 + nj):
        if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE:
            return j
    raise ValueError(f"wheel body {_name(model, mujoco.mjtObj.mjOBJ_BODY, b)!r} has no hinge joint")


def _find_body_el(root: ET.Element, name: str) -> ET.Element:
    for el in root.iter("body"):
        if el.get("name") == name:
            return el
    raise ValueError(f"body {name!r} not found in the MJCF")


def _ensure_wheel_class(root: ET.Element) -> None:
    for d in root.iter("default"):
        if d.get("class") == "wheel":
            return
    top = root.find("default")
    if top is None:
        top = ET.SubElement(root, "default")
    d = ET.SubElement(top, "default", {"class": "wheel"})
    ET.SubElement(d, "geom", {"group": "1"})


def _plane_basis(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal (u, v) with u x v = a; u points as far down (-z) as possible."""
    down = np.array([0.0, 0.0, -1.0])
    u = down - a * (down @ a)
    if np.linalg.norm(u) < 1e-6:
        u = np.array([1.0, 0.0, 0.0]) - a * a[0]
    u /= np.linalg.norm(u)
    v = np.cross(a, u)
    return u, v


@dataclass
class _Wheel:
    """A rigid wheel as compiled: tyre geom element and its geometry in the body frame."""
    name: str
    body_el: ET.Element
    geom_el: ET.Element
    center: np.ndarray   # tyre centre [m], wheel-body frame
    axis: np.ndarray     # spin axis (unit), wheel-body frame
    radius: float        # [m]
    half_width: float    # [m]
    mass: float          # tyre geom mass [kg]


def _wheels_for_edit(root: ET.Element, model: mujoco.MjModel) -> list[_Wheel]:
    out = []
    for b in _wheel_bodies(model):
        bname = _name(model, mujoco.mjtObj.mjOBJ_BODY, b)
        j = _spin_joint(model, b)
        axis = np.array(model.jnt_axis[j], float)
        axis /= np.linalg.norm(axis)
        # the tyre: the largest cylinder geom on the wheel body
        best = None
        for g in range(int(model.body_geomadr[b]), int(model.body_geomadr[b] + model.body_geomnum[b])):
            if model.geom_type[g] != mujoco.mjtGeom.mjGEOM_CYLINDER:
                continue
            if best is None or model.geom_size[g, 0] > model.geom_size[best, 0]:
                best = g
        if best is None:
            raise ValueError(f"wheel {bname!r} has no cylinder geom to carry grousers or "
                             "to replace by a deformable tyre")
        mat = np.zeros(9)
        mujoco.mju_quat2Mat(mat, model.geom_quat[best])
        gz = mat.reshape(3, 3)[:, 2]
        if abs(abs(gz @ axis) - 1.0) > 1e-6:
            raise ValueError(f"wheel {bname!r}: the tyre cylinder's axis is not the spin axis")
        body_el = _find_body_el(root, bname)
        gname = _name(model, mujoco.mjtObj.mjOBJ_GEOM, best)
        geom_el = None
        for el in body_el.findall("geom"):
            if (gname and el.get("name") == gname) or (not gname and el.get("type") == "cylinder"):
                geom_el = el
                break
        if geom_el is None:
            raise ValueError(f"wheel {bname!r}: tyre geom element not found in the MJCF")
        r, h = float(model.geom_size[best, 0]), float(model.geom_size[best, 1])
        if geom_el.get("mass") is not None:
            m = float(geom_el.get("mass"))
        else:
            m = float(geom_el.get("density", 1000.0)) * math.pi * r * r * 2 * h
        out.append(_Wheel(bname, body_el, geom_el, np.array(model.geom_pos[best], float),
                          axis, r, h, m))
    if not out:
        raise ValueError("name_or_path: no wheel bodies found (list them in "
                         "<custom><text name='mjsoil/wheels'>, or name them *wheel*)")
    return out


def _orient(e1: np.ndarray, e2: np.ndarray) -> str:
    return _fmt(*e1, *e2)


def _add_grousers(w: _Wheel, n: int, treads: list[tuple[ET.Element, float, float]] | None) -> None:
    """n box grousers, equally spaced, on the wheel body (or on the nearest tread)."""
    gh, gt, ge = GROUSER["height"], GROUSER["thickness"], GROUSER["embed"]
    half = np.array([(gh + ge) / 2, gt / 2, w.half_width])
    mass = GROUSER["density"] * 8 * half.prod()
    u, v = _plane_basis(w.axis)
    rg = w.radius + (gh - ge) / 2
    for i in range(n):
        th = 2 * math.pi * i / n
        if treads is None:
            er = math.cos(th) * u + math.sin(th) * v
            et = -math.sin(th) * u + math.cos(th) * v
            attrs = {"pos": _fmt(*(w.center + rg * er)), "xyaxes": _orient(er, et)}
            parent = w.body_el
        else:
            # nearest tread; tread frame: x radial, y tangential, z = spin axis
            k = min(range(len(treads)), key=lambda j: abs(math.remainder(th - treads[j][1], 2 * math.pi)))
            parent, thk, rc = treads[k]
            d = math.remainder(th - thk, 2 * math.pi)
            p = np.array([rg * math.cos(d) - rc, rg * math.sin(d), 0.0])
            attrs = {"pos": _fmt(*p),
                     "xyaxes": _fmt(math.cos(d), math.sin(d), 0, -math.sin(d), math.cos(d), 0)}
        ET.SubElement(parent, "geom", {
            "name": f"{w.name}_grouser{i}", "class": "wheel", "type": "box",
            "size": _fmt(*half), "mass": _fmt(mass), **attrs})


def _make_deformable(w: _Wheel, k: int, stiffness: float) -> list[tuple[ET.Element, float, float]]:
    """Replace the rigid tyre by a hub rim plus k tread bodies on radial slides;
    ``stiffness`` [N/m] is the radial spring of one tread at 14 treads (see TYRE)."""
    tt = TYRE["thickness"]
    travel = min(TYRE["travel"], 0.2 * w.radius)
    r_hub = w.radius - tt - travel - 0.005
    if r_hub <= 0.2 * w.radius:
        raise ValueError(f"wheel {w.name!r} (radius {w.radius} m) is too small for a deformable tyre")
    m_hub = TYRE["hub_fraction"] * w.mass
    m_t = (1.0 - TYRE["hub_fraction"]) * w.mass / k
    k_t = stiffness * 14.0 / k
    c_t = 2.0 * TYRE["damping_ratio"] * math.sqrt(k_t * m_t)
    rc = w.radius - tt / 2
    half_t = rc * math.tan(math.pi / k)

    # the rim: the old tyre element, shrunk to the hub radius
    g = w.geom_el
    g.set("name", f"{w.name}_hub")
    g.set("class", "wheel")
    if g.get("fromto") is not None:
        g.set("size", _fmt(r_hub))
    else:
        g.set("size", _fmt(r_hub, w.half_width))
    g.attrib.pop("density", None)
    g.set("mass", _fmt(m_hub))

    u, v = _plane_basis(w.axis)
    treads = []
    for i in range(k):
        th = 2 * math.pi * i / k
        er = math.cos(th) * u + math.sin(th) * v
        et = -math.sin(th) * u + math.cos(th) * v
        tb = ET.SubElement(w.body_el, "body", {
            "name": f"{w.name}_tread{i}", "pos": _fmt(*(w.center + rc * er)),
            "xyaxes": _orient(er, et)})
        ET.SubElement(tb, "joint", {
            "name": f"{w.name}_tread{i}", "type": "slide", "axis": "1 0 0",
            "stiffness": _fmt(k_t), "damping": _fmt(c_t), "springref": "0",
            "range": _fmt(-travel, TYRE["rebound"]), "limited": "true",
            "armature": "0.0005"})
        ET.SubElement(tb, "geom", {
            "name": f"{w.name}_tread{i}_geom", "class": "wheel", "type": "box",
            "size": _fmt(tt / 2, half_t, w.half_width), "mass": _fmt(m_t)})
        treads.append((tb, th, rc))
    return treads


_OBST_SIZES = {"box": 3, "sphere": 1, "ellipsoid": 3, "cylinder": 2, "capsule": 2}


def _add_world(root: ET.Element, floor: bool, obstacles: Sequence[Mapping[str, Any]]) -> None:
    wb = root.find("worldbody")
    if wb is None:
        wb = ET.SubElement(root, "worldbody")
    asset = root.find("asset")
    if asset is None:
        asset = ET.Element("asset")
        root.insert(list(root).index(wb), asset)
    have = {el.get("name") for el in asset}
    if floor and "mjsoil_floor" not in have:
        ET.SubElement(asset, "texture", {
            "name": "mjsoil_floor", "type": "2d", "builtin": "checker", "width": "512",
            "height": "512", "rgb1": "0.42 0.40 0.36", "rgb2": "0.5 0.48 0.44",
            "mark": "edge", "markrgb": "0.3 0.3 0.3"})
        ET.SubElement(asset, "material", {
            "name": "mjsoil_floor", "texture": "mjsoil_floor", "texrepeat": "1 1",
            "texuniform": "true", "reflectance": "0"})
        if not any(el.tag == "texture" and el.get("type") == "skybox" for el in asset):
            ET.SubElement(asset, "texture", {
                "name": "mjsoil_sky", "type": "skybox", "builtin": "gradient", "width": "256",
                "height": "256", "rgb1": "0.55 0.65 0.8", "rgb2": "0.15 0.15 0.2"})
    if obstacles and "mjsoil_rock" not in have:
        ET.SubElement(asset, "material", {"name": "mjsoil_rock", "rgba": "0.45 0.42 0.4 1"})
    contact = {"contype": "1", "conaffinity": "1", "condim": "3",
               "friction": "0.8 0.005 0.0001", "solref": "0.005 1",
               "solimp": "0.95 0.99 0.001", "group": "0"}
    if floor:
        ET.SubElement(wb, "geom", {"name": "floor", "type": "plane", "size": "0 0 0.05",
                                   "material": "mjsoil_floor", **contact})
    for i, ob in enumerate(obstacles):
        if not isinstance(ob, Mapping):
            raise ValueError(f"obstacles[{i}] must be a dict like "
                             "{'type': 'box', 'pos': (x, y, z), 'size': (hx, hy, hz)}")
        typ = ob.get("type", "box")
        if typ not in _OBST_SIZES:
            raise ValueError(f"obstacles[{i}]['type'] = {typ!r} is invalid; valid: "
                             f"{', '.join(_OBST_SIZES)}")
        pos = np.asarray(ob.get("pos", (0.0, 0.0, 0.0)), float).ravel()
        size = np.asarray(ob.get("size", ()), float).ravel()
        if pos.shape != (3,) or not np.all(np.isfinite(pos)):
            raise ValueError(f"obstacles[{i}]['pos'] must be 3 finite numbers, got {ob.get('pos')!r}")
        if size.shape != (_OBST_SIZES[typ],) or not np.all(size > 0):
            raise ValueError(f"obstacles[{i}]['size'] for a {typ} must be {_OBST_SIZES[typ]} "
                             f"positive numbers [m], got {ob.get('size')!r}")
        attrs = {"name": f"obstacle_{i}", "type": typ, "pos": _fmt(*pos),
                 "size": _fmt(*size), "material": "mjsoil_rock", **contact}
        for key in ("euler", "quat", "axisangle", "zaxis"):
            if key in ob:
                attrs[key] = _fmt(*np.asarray(ob[key], float).ravel())
        if "rgba" in ob:
            attrs["rgba"] = _fmt(*np.asarray(ob["rgba"], float).ravel())
            attrs.pop("material")
        if "friction" in ob:
            fr = np.atleast_1d(np.asarray(ob["friction"], float))
            attrs["friction"] = _fmt(*fr) if fr.size == 3 else _fmt(fr[0], 0.005, 0.0001)
        ET.SubElement(wb, "geom", attrs)


# ------------------------------------------------------------------------ loading
def load_xml(name_or_path: str | pathlib.Path, grousers: bool = False, tires: str = "rigid",
             n_grousers: int = 12, n_treads: int = 14, floor: bool = False,
             obstacles: Iterable[Mapping[str, Any]] = (),
             tyre_stiffness: float | None = None) -> str:
    """MJCF text of a rover with the requested options.

    Parameters
    ----------
    name_or_path : a bundled rover name (see :func:`names`), a path to a user's
        MJCF file (its wheels are the bodies listed in ``mjsoil/wheels`` or the
        bodies named ``*wheel*`` with a hinge), or MJCF text.
    grousers : add ``n_grousers`` box grousers, 10 mm proud, 5 mm thick, across
        each tyre (class ``wheel``, named ``<wheel>_grouser<i>``).
    tires : ``"rigid"`` (default) or ``"deformable"``: a hub rim plus a ring of
        ``n_treads`` tread blocks (``<wheel>_tread<i>``) on radial slide joints,
        spring and damper per :data:`TYRE`.
    n_grousers : >= 0. n_treads : >= 6.
    tyre_stiffness : a deformable tyre's radial spring per tread at 14 treads
        [N/m] (scaled by 14/n_treads, see :data:`TYRE`; default
        ``TYRE["stiffness"]``); only with ``tires="deformable"``.
    floor : add a rigid ground plane named ``floor`` (z = 0, friction 0.8).
    obstacles : dicts ``{"type": "box"|"sphere"|"ellipsoid"|"cylinder"|"capsule",
        "pos": (x, y, z), "size": (...), ["euler"|"quat": ..., "rgba": ...,
        "friction": ...]}``, added as static world geoms ``obstacle_<i>``.
    """
    _v.choice("tires", tires, _TIRES)
    n_grousers = _v.positive_int("n_grousers", n_grousers, minimum=0)
    n_treads = _v.positive_int("n_treads", n_treads, minimum=6)
    if tyre_stiffness is not None:
        tyre_stiffness = _v.positive("tyre_stiffness", tyre_stiffness, "N/m")
        if tires != "deformable":
            raise ValueError(f"tyre_stiffness = {tyre_stiffness!r} N/m needs tires='deformable' "
                             f"(got tires={tires!r})")
    stiffness = TYRE["stiffness"] if tyre_stiffness is None else tyre_stiffness
    if isinstance(obstacles, Mapping):
        raise ValueError("obstacles must be a sequence of dicts, not a single dict")
    obstacles = list(obstacles)

    text, base = _resolve(name_or_path)
    root = _parse(text)
    if root.tag != "mujoco":
        raise ValueError("name_or_path: the MJCF root element must be <mujoco>")
    _expand_includes(root, base)
    _absolute_dirs(root, base)

    if grousers or tires == "deformable":
        model = _compile(root)
        wheels = _wheels_for_edit(root, model)
        _ensure_wheel_class(root)
        for w in wheels:
            treads = _make_deformable(w, n_treads, stiffness) if tires == "deformable" else None
            if grousers and n_grousers > 0:
                _add_grousers(w, n_grousers, treads)
    if floor or obstacles:
        _add_world(root, floor, obstacles)
    return ET.tostring(root, encoding="unicode")


def load_model(name_or_path: str | pathlib.Path, grousers: bool = False, tires: str = "rigid",
               n_grousers: int = 12, n_treads: int = 14, floor: bool = False,
               obstacles: Iterable[Mapping[str, Any]] = ()) -> mujoco.MjModel:
    """Compiled :class:`mujoco.MjModel`; arguments as :func:`load_xml`."""
    xml = load_xml(name_or_path, grousers=grousers, tires=tires, n_grousers=n_grousers,
                   n_treads=n_treads, floor=floor, obstacles=obstacles)
    return mujoco.MjModel.from_xml_string(xml)


# --------------------------------------------------------------------- geometry
def geom_support(model: mujoco.MjModel, gid: int, xmat: np.ndarray, d: np.ndarray) -> float:
    """Support distance of geom ``gid`` (orientation ``xmat``, 3x3) along the unit
    world direction ``d``: ``max_p (p - centre) . d`` over the geom's points."""
    s = model.geom_size[gid]
    dl = np.asarray(xmat).reshape(3, 3).T @ d
    t = model.geom_type[gid]
    if t == mujoco.mjtGeom.mjGEOM_SPHERE:
        return float(s[0])
    if t == mujoco.mjtGeom.mjGEOM_BOX:
        return float(np.abs(dl) @ s)
    if t == mujoco.mjtGeom.mjGEOM_CAPSULE:
        return float(s[0] + s[1] * abs(dl[2]))
    if t == mujoco.mjtGeom.mjGEOM_CYLINDER:
        return float(s[1] * abs(dl[2]) + s[0] * math.sqrt(max(0.0, 1.0 - dl[2] ** 2)))
    if t == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
        return float(np.linalg.norm(s * dl))
    return float(model.geom_rbound[gid])


def lowest_point(model: mujoco.MjModel, data: mujoco.MjData, geom_ids: Iterable[int]) -> float:
    """Lowest world z [m] over the given geoms at the current pose (after mj_kinematics)."""
    ez = np.array([0.0, 0.0, 1.0])
    return min(float(data.geom_xpos[g, 2]) - geom_support(model, g, data.geom_xmat[g], ez)
               for g in geom_ids)


def wheel_rig_xml(radius: float = 0.5, half_width: float = 0.2, carriage_mass: float = 449.5,
                  wheel_mass: float = 50.0, kv: float = 20000.0, force_limit: float = 20000.0,
                  timestep: float = 0.002, slide_x: bool = True, tow_kv: float | None = None,
                  tow_force_limit: float = 5000.0, spin_damping: float = 0.0) -> str:
    """MJCF of a single rigid wheel test rig (a bevameter-style single-wheel
    tester): a carriage of ``carriage_mass`` [kg] on slide-z (and, with
    ``slide_x``, slide-x) joints carries a cylinder wheel of ``radius`` and
    ``half_width`` [m], ``wheel_mass`` [kg], driven by a velocity servo
    (``ctrl[0]``: wheel speed [rad/s]; gain ``kv`` [N m s/rad], torque capped
    at ``force_limit`` [N m]). With ``tow_kv`` [N s/m] the wheel is towed
    instead: a velocity servo on slide-x (``ctrl[0]``: carriage speed [m/s],
    force capped at ``tow_force_limit`` [N]) and a free wheel, its hinge
    damped by ``spin_damping`` [N m s/rad]. The carriage's box is visual
    only: the wheel alone touches the soil. The defaults are Chrono SCM's
    benchmark wheel (0.5 m radius, 0.4 m wide, 4900 N total load)."""
    if tow_kv is not None and not slide_x:
        raise ValueError("tow_kv needs slide_x=True: the tow servo drives the slide-x joint")
    xj = '<joint name="rig_x" type="slide" axis="1 0 0"/>' if slide_x else ""
    damp = f' damping="{spin_damping}"' if spin_damping else ""
    servo = (f'<velocity name="tow" joint="rig_x" kv="{tow_kv}" '
             f'forcerange="{-tow_force_limit} {tow_force_limit}"/>' if tow_kv is not None else
             f'<velocity name="spin_v" joint="spin" kv="{kv}" '
             f'forcerange="{-force_limit} {force_limit}"/>')
    return f"""
<mujoco model="wheel_rig">
  <option timestep="{timestep}" integrator="implicitfast"/>
  <worldbody>
    <body name="carriage" pos="0 0 {radius + 0.002}">
      {xj}
      <joint name="rig_z" type="slide" axis="0 0 1"/>
      <geom type="box" size=".05 .05 .05" mass="{carriage_mass}" contype="0" conaffinity="0"
            group="3"/>
      <body name="wheel">
        <joint name="spin" type="hinge" axis="0 1 0"{damp}/>
        <geom name="wheel_geom" type="cylinder" zaxis="0 1 0" size="{radius} {half_width}"
              mass="{wheel_mass}"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    {servo}
  </actuator>
</mujoco>"""


# ------------------------------------------------------------------------- info
@dataclass(frozen=True)
class RoverInfo:
    """What a controller or the soil coupler needs to know about a rover.

    Ids index the MjModel's arrays; per-wheel tuples follow ``wheel_names``.
    Geometry is measured at ``qpos0``, in the root body's frame.
    """
    name: str                                  # mjsoil/rover text or the model name
    root_body_id: int                          # top body of the rover (child of world)
    wheel_names: tuple[str, ...]
    wheel_body_ids: tuple[int, ...]
    wheel_joint_ids: tuple[int, ...]           # spin hinge of each wheel
    wheel_geom_ids: tuple[tuple[int, ...], ...]  # all wheel geoms (tyre, grousers, treads)
    drive_actuator_ids: tuple[int, ...]        # motor on each wheel's spin joint, -1 if none
    joint_actuator_ids: tuple[int, ...]        # every other actuator (body joints)
    wheel_side: tuple[int, ...]                # +1 left (y > 0), -1 right, 0 on the centre line
    wheel_pos: tuple[tuple[float, float, float], ...]  # wheel centres, root frame [m]
    total_mass: float                          # [kg]
    wheel_radius: float                        # tyre radius, grousers excluded [m]
    wheel_width: float                         # [m]
    track: float                               # left-right wheel distance [m], 0 if planar
    wheelbase: float                           # front-rear axle distance [m]
    planar: bool                               # root joints are slide x, slide z, hinge y

    @property
    def wheel_geoms_flat(self) -> tuple[int, ...]:
        return tuple(g for gs in self.wheel_geom_ids for g in gs)


def info(model: mujoco.MjModel) -> RoverInfo:
    """Describe a rover model (bundled or user) from its names and geometry."""
    if not isinstance(model, mujoco.MjModel):
        raise ValueError(f"model must be a mujoco.MjModel, got {type(model).__name__}")
    wb = _wheel_bodies(model)
    if not wb:
        raise ValueError("model has no wheel bodies (list them in mjsoil/wheels or name them *wheel*)")
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)

    root = wb[0]
    while int(model.body_parentid[root]) != 0:
        root = int(model.body_parentid[root])
    Rr = data.xmat[root].reshape(3, 3)
    pr = data.xpos[root]

    joints, geoms, drives, sides, wpos = [], [], [], [], []
    radius, wmin, wmax = 0.0, math.inf, -math.inf
    for b in wb:
        j = _spin_joint(model, b)
        joints.append(j)
        gs = []
        for sb in _subtree(model, b):
            for g in range(int(model.body_geomadr[sb]), int(model.body_geomadr[sb] + model.body_geomnum[sb])):
                gn = _name(model, mujoco.mjtObj.mjOBJ_GEOM, g)
                if "wheel" in gn.lower() or (not gn and model.geom_group[g] == 1):
                    gs.append(g)
        geoms.append(tuple(gs))
        a = data.xaxis[j] / np.linalg.norm(data.xaxis[j])
        c = data.xanchor[j]
        u, _ = _plane_basis(a)
        for g in gs:
            if "grouser" in _name(model, mujoco.mjtObj.mjOBJ_GEOM, g):
                continue
            p = data.geom_xpos[g] - c
            ax = p @ a
            rad = p - ax * a
            dist = np.linalg.norm(rad)
            er = rad / dist if dist > 1e-9 else u
            radius = max(radius, dist + geom_support(model, g, data.geom_xmat[g], er))
            wmax = max(wmax, ax + geom_support(model, g, data.geom_xmat[g], a))
            wmin = min(wmin, ax - geom_support(model, g, data.geom_xmat[g], -a))
        act = -1
        for i in range(model.nu):
            if model.actuator_trntype[i] == mujoco.mjtTrn.mjTRN_JOINT and model.actuator_trnid[i, 0] == j:
                act = i
                break
        drives.append(act)
        pl = Rr.T @ (data.xpos[b] - pr)
        wpos.append(tuple(float(x) for x in pl))
        sides.append(1 if pl[1] > 1e-3 else (-1 if pl[1] < -1e-3 else 0))

    others = tuple(i for i in range(model.nu) if i not in set(drives))
    ys = np.array([p[1] for p in wpos])
    xs = np.array([p[0] for p in wpos])
    sd = np.array(sides)
    track = float(ys[sd > 0].mean() - ys[sd < 0].mean()) if (sd > 0).any() and (sd < 0).any() else 0.0

    j0, nj = int(model.body_jntadr[root]), int(model.body_jntnum[root])
    jt = [int(model.jnt_type[j]) for j in range(j0, j0 + nj)]
    planar = False
    if nj and mujoco.mjtJoint.mjJNT_FREE not in jt:
        slides = [model.jnt_axis[j] for j in range(j0, j0 + nj) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_SLIDE]
        hinges = [model.jnt_axis[j] for j in range(j0, j0 + nj) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE]
        planar = (len(slides) == 2 and len(hinges) == 1 and abs(abs(hinges[0][1]) - 1) < 1e-9
                  and all(abs(s[1]) < 1e-9 for s in slides))

    name = _text_field(model, "mjsoil/rover")
    if not name:
        name = bytes(model.names).split(b"\0", 1)[0].decode()
    return RoverInfo(
        name=name, root_body_id=int(root),
        wheel_names=tuple(_name(model, mujoco.mjtObj.mjOBJ_BODY, b) for b in wb),
        wheel_body_ids=tuple(int(b) for b in wb), wheel_joint_ids=tuple(joints),
        wheel_geom_ids=tuple(geoms), drive_actuator_ids=tuple(drives),
        joint_actuator_ids=others, wheel_side=tuple(sides), wheel_pos=tuple(wpos),
        total_mass=float(model.body_subtreemass[root]), wheel_radius=float(radius),
        wheel_width=float(wmax - wmin), track=track,
        wheelbase=float(xs.max() - xs.min()), planar=bool(planar))
