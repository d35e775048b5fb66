"""Rendering helpers: the soil as a visual-only MuJoCo height field, video
frames, and the rut pictures of a rollout.

The soil is drawn by a ``<hfield>`` geom that has to exist when the model is
compiled, so a scene is built from the rover's MJCF text
(:func:`scene_xml`): a height field the size of the soil grid, a world geom
``soil_visual`` that shows it (``contype = conaffinity = 0``: it never
collides, the carpet is the ground), a floor under the soil bin, a sky, and a
low sun across the direction of travel so that the ruts show by their
shading. Heights are true to scale: the height field spans the loose soil
from just under its rigid substratum to a few cm above its highest rest
point, and :func:`update_hfield` writes the carpet's surface into it
(normalised to that span) before a frame is drawn.

Drawing cost. A software rasteriser (Mesa's llvmpipe, what EGL gives on a
machine without a GPU) pays for every height-field cell twice per frame: once
to upload it (``mjr_uploadHField`` rebuilds the whole field) and once to draw
its two triangles; and it pays per pixel for shadow maps, mirror reflections
and multisampling. So a large soil can be drawn in two levels
(:func:`layout_for` with ``coarsen`` and ``near``): a coarse field over the
whole soil, and a window at the soil's own resolution that follows the
tracked body (the ruts near the camera keep every node); and
:class:`FrameRenderer` turns the per-pixel effects off on a software
rasteriser (:func:`software_gl`).

MuJoCo needs an OpenGL context: set ``MUJOCO_GL=egl`` (headless) before
``mujoco`` is first imported (the CLI and :mod:`mjsoil.tools.rollout` do it).
"""
from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["HFieldLayout", "layout_for", "scene_xml", "update_hfield", "upload_hfield",
           "resample", "software_gl", "Camera", "FrameRenderer", "plot_rut_depth",
           "plot_rut_section"]

#: colour of the soil (dry sand)
SAND_RGBA = (0.78, 0.68, 0.50, 1.0)
#: height field name and the geom that shows it
HFIELD = "soil"
HFIELD_GEOM = "soil_visual"
#: the fine window of a two-level soil, and its geom
NEAR_HFIELD = "soil_near"
NEAR_GEOM = "soil_near_visual"
#: headroom of the height field above the highest rest point [m] (bulldozed heave)
HEAVE = 0.08
#: most height-field columns / rows drawn (the carpet is resampled onto fewer)
MAX_SAMPLES = 2048


@dataclass(frozen=True)
class HFieldLayout:
    """Where the visual height field lies, in world coordinates [m].

    Columns run along x from ``x0`` to ``x1``, rows along y from ``y0`` to
    ``y1`` (row 0 at ``y0``); the value 0 is at world height ``z0`` and 1 at
    ``z0 + zsize``; ``zbase`` is the depth of the box drawn under ``z0``.

    A two-level soil also has a window (``near_cells`` = (rows, columns) of
    the coarse field's cells, (0, 0) for none) drawn with ``refine`` samples
    per coarse cell along each axis, moved to follow the tracked body.
    """
    x0: float
    x1: float
    y0: float
    y1: float
    nrow: int
    ncol: int
    z0: float
    zsize: float
    zbase: float = 0.02
    near_cells: tuple[int, int] = (0, 0)
    refine: int = 1

    @property
    def center(self) -> tuple[float, float, float]:
        return (0.5 * (self.x0 + self.x1), 0.5 * (self.y0 + self.y1), self.z0)

    @property
    def size(self) -> tuple[float, float, float, float]:
        return (0.5 * (self.x1 - self.x0), 0.5 * (self.y1 - self.y0), self.zsize, self.zbase)

    @property
    def near_shape(self) -> tuple[int, int]:
        """(nrow, ncol) of the window's height field; (0, 0) for none."""
        cy, cx = self.near_cells
        return (cy * self.refine + 1, cx * self.refine + 1) if cy and cx else (0, 0)

    @property
    def near_size(self) -> tuple[float, float, float, float]:
        """MJCF ``size`` of the window's height field [m]."""
        cy, cx = self.near_cells
        return (0.5 * cx * (self.x1 - self.x0) / (self.ncol - 1),
                0.5 * cy * (self.y1 - self.y0) / (self.nrow - 1), self.zsize, self.zbase)


def layout_for(carpet_model, heave: float = HEAVE, max_samples: int = MAX_SAMPLES, *,
               coarsen: int = 1, near: tuple[float, float] | None = None) -> HFieldLayout:
    """The height-field layout that mirrors a :class:`~mjsoil.soil.carpet.CarpetModel`:
    one sample per soil node (at most ``max_samples`` per axis); a 2D chain
    is drawn as a strip of its width, one cell per ``dx`` across.

    ``coarsen`` > 1 (3D soils): one sample every ``coarsen`` nodes along each
    axis (the far soil, where a cell covers few pixels); with ``near`` =
    (length along x, width along y) [m], a window of that size (rounded to
    whole coarse cells, at most the soil) is drawn at the soil's own
    resolution around the tracked body (:class:`FrameRenderer`)."""
    m = carpet_model
    if isinstance(coarsen, bool) or not isinstance(coarsen, (int, np.integer)) or coarsen < 1:
        raise ValueError(f"coarsen = {coarsen!r} is invalid: must be an integer >= 1 "
                         f"(soil nodes per drawn sample)")
    if near is not None and (len(near) != 2 or not all(math.isfinite(float(a)) and float(a) > 0
                                                       for a in near)):
        raise ValueError(f"near = {near!r} is invalid: must be (length, width) > 0 m")
    x0, x1 = float(m.x[0]), float(m.x[-1])
    if m.dims == 2:
        coarsen = 1                    # a chain is one strip: nothing to spare
        y0, y1 = float(m.y[0] - m.dy / 2), float(m.y[0] + m.dy / 2)
        nrow = min(max(2, int(round(m.dy / m.dx)) + 1), max_samples)
    else:
        y0, y1 = float(m.y[0]), float(m.y[-1])
        nrow = min(math.ceil((m.ny - 1) / coarsen - 1e-9) + 1, max_samples)
    ncol = min(math.ceil((m.nx - 1) / coarsen - 1e-9) + 1, max_samples)
    # the loose soil cannot go below its substratum: that is the bottom
    z0 = float(np.min(m.substratum)) - 0.005
    ztop = float(np.max(m.rest_z[-1])) + heave
    cells = (0, 0)
    if coarsen > 1 and near is not None and nrow > 2 and ncol > 2:
        cy = int(np.clip(round(float(near[1]) / ((y1 - y0) / (nrow - 1))), 1, nrow - 1))
        cx = int(np.clip(round(float(near[0]) / ((x1 - x0) / (ncol - 1))), 1, ncol - 1))
        if cy < nrow - 1 or cx < ncol - 1:
            cells = (cy, cx)
        else:                          # the window is the whole soil: one fine field
            return layout_for(m, heave, max_samples)
    return HFieldLayout(x0, x1, y0, y1, int(nrow), int(ncol), z0, ztop - z0,
                        near_cells=cells, refine=int(coarsen) if cells[0] else 1)


# ------------------------------------------------------------------- the scene
def _fmt(*v) -> str:
    return " ".join(f"{float(a):.6g}" for a in v)


def _child(parent: ET.Element, tag: str, first: bool = False) -> ET.Element:
    el = parent.find(tag)
    if el is None:
        el = ET.Element(tag)
        if first:
            parent.insert(0, el)
        else:
            parent.append(el)
    return el


def scene_xml(rover_xml: str, layout: HFieldLayout, *, width: int = 640, height: int = 480,
              sand_rgba=SAND_RGBA, sun_azimuth_deg: float = 120.0,
              sun_elevation_deg: float = 28.0, shadows: bool = True,
              shadow_size: int = 4096, texture: bool = True) -> str:
    """The rover's MJCF text plus a visual-only soil height field laid out as
    ``layout``, a floor under the soil bin, a sky and lights.

    The sun is a directional light ``sun_elevation_deg`` above the horizon,
    shining from azimuth ``sun_azimuth_deg`` (90 = from +y, across ruts that
    run along x): a low sun shades the rut walls, at true height scale.
    ``width`` x ``height`` pixels must fit the offscreen buffer, which is
    enlarged as needed.
    """
    root = ET.fromstring(rover_xml)
    if root.tag != "mujoco":
        raise ValueError("rover_xml: the MJCF root element must be <mujoco>")
    for el in root.iter():
        if el.get("name") in (HFIELD, HFIELD_GEOM, NEAR_HFIELD, NEAR_GEOM) and \
                el.tag in ("hfield", "geom"):
            raise ValueError(f"rover_xml already has a {el.tag} named {el.get('name')!r}")

    vis = _child(root, "visual")
    glob = _child(vis, "global")
    glob.set("offwidth", str(max(int(glob.get("offwidth", 640)), int(width))))
    glob.set("offheight", str(max(int(glob.get("offheight", 480)), int(height))))
    # a dim headlight: the sun's shading carries the relief
    head = _child(vis, "headlight")
    head.set("ambient", "0.22 0.22 0.24")
    head.set("diffuse", "0.22 0.22 0.22")
    head.set("specular", "0.02 0.02 0.02")
    _child(vis, "quality").set("shadowsize", str(int(shadow_size)))
    # the sun alone casts shadows (each shadow-casting light redraws the whole
    # height field, which is the cost of a frame on a software renderer)
    for light in root.iter("light"):
        light.set("castshadow", "false")
    _child(vis, "map").set("zfar", "60")
    haze = _child(vis, "rgba")
    haze.set("haze", "0.62 0.70 0.80 1")

    asset = _child(root, "asset")
    ET.SubElement(asset, "texture", dict(name="mjsoil_sky", type="skybox", builtin="gradient",
                                         rgb1="0.55 0.68 0.85", rgb2="0.12 0.16 0.24",
                                         width="512", height="3072"))
    ET.SubElement(asset, "texture", dict(name="mjsoil_grid", type="2d", builtin="checker",
                                         rgb1="0.30 0.31 0.33", rgb2="0.24 0.25 0.27",
                                         width="512", height="512", mark="edge",
                                         markrgb="0.36 0.37 0.39"))
    ET.SubElement(asset, "material", dict(name="mjsoil_floor", texture="mjsoil_grid",
                                          texrepeat="1 1", texuniform="true",
                                          reflectance="0.05"))
    sand = dict(name="mjsoil_sand", rgba=_fmt(*sand_rgba), specular="0.08",
                shininess="0.05", reflectance="0")
    if texture and not layout.near_cells[0]:
        # fine speckle: gives the eye a scale and shows the soil is still.
        # Not on a two-level soil: texture coordinates follow a geom, so the
        # speckle would have to repeat once per coarse cell to stay put as
        # the window moves, and texturing costs a software rasteriser a
        # quarter of the frame
        ET.SubElement(asset, "texture", dict(name="mjsoil_speckle", type="2d", builtin="flat",
                                             mark="random", random="0.25", rgb1="1 1 1",
                                             rgb2="1 1 1", markrgb="0.80 0.78 0.74",
                                             width="512", height="512"))
        sand.update(texture="mjsoil_speckle", texrepeat=_fmt(
            max(1, round((layout.x1 - layout.x0) / 1.0)), max(1, round((layout.y1 - layout.y0) / 1.0))))
    ET.SubElement(asset, "material", sand)
    ET.SubElement(asset, "hfield", dict(name=HFIELD, nrow=str(layout.nrow),
                                        ncol=str(layout.ncol), size=_fmt(*layout.size)))
    nrn, ncn = layout.near_shape
    if nrn:
        ET.SubElement(asset, "hfield", dict(name=NEAR_HFIELD, nrow=str(nrn), ncol=str(ncn),
                                            size=_fmt(*layout.near_size)))

    world = _child(root, "worldbody")
    cx, cy, cz = layout.center
    ET.SubElement(world, "geom", dict(name=HFIELD_GEOM, type="hfield", hfield=HFIELD,
                                      pos=_fmt(cx, cy, cz), contype="0", conaffinity="0",
                                      group="0", material="mjsoil_sand"))
    if nrn:      # placed at the soil's corner; FrameRenderer moves it with the body
        hx, hy = layout.near_size[:2]
        ET.SubElement(world, "geom", dict(name=NEAR_GEOM, type="hfield", hfield=NEAR_HFIELD,
                                          pos=_fmt(layout.x0 + hx, layout.y0 + hy, cz),
                                          contype="0", conaffinity="0", group="0",
                                          material="mjsoil_sand"))
    half = max(layout.x1 - layout.x0, layout.y1 - layout.y0) / 2 + 20.0
    ET.SubElement(world, "geom", dict(name="mjsoil_floor", type="plane",
                                      pos=_fmt(cx, cy, layout.z0 - layout.zbase),
                                      size=_fmt(half, half, 1.0), material="mjsoil_floor",
                                      contype="0", conaffinity="0", group="0"))
    az, el = math.radians(sun_azimuth_deg), math.radians(sun_elevation_deg)
    # the shadow map looks from the light's position along its direction:
    # put the sun upwind of the soil, outside it
    sun_reach = 0.6 * math.hypot(layout.x1 - layout.x0, layout.y1 - layout.y0) + 5.0
    sun_dir = -np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    ET.SubElement(world, "light", dict(name="mjsoil_sun", directional="true",
                                       castshadow="true" if shadows else "false",
                                       pos=_fmt(*(np.array([cx, cy, cz]) - sun_reach * sun_dir)),
                                       dir=_fmt(*sun_dir),
                                       diffuse="0.85 0.80 0.72", specular="0.1 0.1 0.1",
                                       ambient="0.10 0.11 0.13"))
    ET.SubElement(world, "light", dict(name="mjsoil_fill", directional="true",
                                       castshadow="false", pos=_fmt(cx, cy, cz + 10),
                                       dir="0.3 0.2 -1", diffuse="0.12 0.12 0.14",
                                       specular="0 0 0"))
    return ET.tostring(root, encoding="unicode")


# ------------------------------------------------------------ the soil surface
def _axis_weights(src: np.ndarray, dst: np.ndarray):
    """Indices and weights of a linear interpolation from nodes ``src``
    (uniform, increasing) to points ``dst`` (clamped to the nodes' range)."""
    if src.size == 1:
        return np.zeros(dst.size, int), np.zeros(dst.size)
    f = np.clip((dst - src[0]) / (src[1] - src[0]), 0.0, src.size - 1.0)
    i0 = np.minimum(f.astype(int), src.size - 2)
    return i0, f - i0


def resample(z: np.ndarray, x: np.ndarray, y: np.ndarray, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """Bilinear resample of ``z`` (ny, nx) given at nodes ``x`` (nx,), ``y``
    (ny,) onto the grid ``xs`` x ``ys`` -> (len(ys), len(xs)); points off the
    grid take the nearest edge value; a single row (``ny == 1``) is
    replicated along y."""
    z = np.asarray(z, float)
    i0, tx = _axis_weights(np.asarray(x, float), np.asarray(xs, float))
    if z.shape[1] == 1:
        zx = np.repeat(z, len(xs), axis=1)
    else:
        zx = z[:, i0] * (1.0 - tx) + z[:, i0 + 1] * tx
    if z.shape[0] == 1:
        return np.repeat(zx, len(ys), axis=0)
    j0, ty = _axis_weights(np.asarray(y, float), np.asarray(ys, float))
    return zx[j0] * (1.0 - ty)[:, None] + zx[j0 + 1] * ty[:, None]


def _hfield_geom(model, hid: int) -> int:
    for g in range(model.ngeom):
        if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_HFIELD and model.geom_dataid[g] == hid:
            return g
    raise ValueError(f"no geom shows height field {hid}")


def _hfield_id(model, hfield) -> int:
    hid = hfield if isinstance(hfield, (int, np.integer)) else \
        mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_HFIELD, hfield)
    if hid < 0 or hid >= model.nhfield:
        raise ValueError(f"the model has no height field {hfield!r} (build it with scene_xml)")
    return int(hid)


def upload_hfield(model, renderer, hfield=HFIELD) -> None:
    """Send height field ``hfield`` of ``model`` to the renderer's GPU context.

    ``mujoco.Renderer`` (mujoco 4.x) has no public accessor to its
    ``MjrContext``: the private ``_mjr_context`` is used, with its GL context
    made current first."""
    hid = _hfield_id(model, hfield)
    gl = getattr(renderer, "_gl_context", None)
    if gl is not None:
        gl.make_current()
    con = getattr(renderer, "_mjr_context", None)
    if con is None:
        raise RuntimeError("the renderer has no MjrContext (closed?)")
    mujoco.mjr_uploadHField(model, con, hid)


def _source(carpet):
    """(z (ny, nx) [m], x (nx,), y (ny,)) of the soil's visible surface."""
    if hasattr(carpet, "height_grid"):
        x, y = carpet.height_grid()
        return carpet.height_map(), x, y
    return carpet.surface(), carpet.model.x, carpet.model.y


def _write(model, hid: int, z: np.ndarray, z0: float) -> np.ndarray:
    """World heights ``z`` [m] into height field ``hid`` (0 at ``z0``, 1 at
    ``z0`` plus its height range); returns the values written."""
    adr, n = int(model.hfield_adr[hid]), int(model.hfield_nrow[hid] * model.hfield_ncol[hid])
    v = np.clip((z - z0) / float(model.hfield_size[hid, 2]), 0.0, 1.0).ravel()
    model.hfield_data[adr:adr + n] = v
    return v


def update_hfield(model, carpet, renderer=None, hfield=HFIELD) -> np.ndarray:
    """Write the soil's current surface into height field ``hfield``.

    ``carpet``: a :class:`~mjsoil.soil.carpet.Carpet`, or a
    :class:`~mjsoil.cosim.coupler.SoilCoupling` (then its visible surface: the
    refinement surface when it is on). The surface is resampled bilinearly onto the
    height-field grid (the geom's placement gives the world coordinates; a
    2D chain is replicated across its strip) and normalised to the field's
    height range, true to scale (a tiled soil, ``storage="tiled"``: its
    height anywhere, not only in its window). With a ``renderer``, the field is uploaded
    to its context too: pass one only when a frame is about to be drawn.
    Returns the (nrow, ncol) world heights written [m]."""
    hid = _hfield_id(model, hfield)
    g = _hfield_geom(model, hid)
    nrow, ncol = int(model.hfield_nrow[hid]), int(model.hfield_ncol[hid])
    hx, hy = (float(a) for a in model.hfield_size[hid, :2])
    cx, cy, cz = (float(a) for a in model.geom_pos[g])
    xs, ys = np.linspace(cx - hx, cx + hx, ncol), np.linspace(cy - hy, cy + hy, nrow)
    if getattr(carpet, "tiles", None) is not None:
        # a tiled soil: its dense window is only part of it; its height
        # query reads the window, the stored tiles and the untouched terrain
        z = carpet.height(*np.meshgrid(xs, ys))
    else:
        z = resample(*_source(carpet), xs, ys)
    _write(model, hid, z, cz)
    if renderer is not None:
        upload_hfield(model, renderer, hid)
    return z


_SOFTWARE_GL = None
#: substrings of GL_RENDERER that name a software rasteriser
SOFTWARE_RENDERERS = ("llvmpipe", "softpipe", "swrast", "software", "gdi generic")


def software_gl() -> bool:
    """Whether OpenGL here rasterises on the CPU (Mesa llvmpipe / softpipe,
    OSMesa: EGL on a machine without a GPU). Asked once per process, from a
    16 x 16 context of the ``MUJOCO_GL`` backend; False when that fails."""
    global _SOFTWARE_GL
    if _SOFTWARE_GL is None:
        if os.environ.get("MUJOCO_GL", "").lower() == "osmesa":
            _SOFTWARE_GL = True
        else:
            try:
                ctx = mujoco.GLContext(16, 16)
                try:
                    ctx.make_current()
                    from OpenGL import GL
                    name = (GL.glGetString(GL.GL_RENDERER) or b"").decode(errors="replace")
                finally:
                    ctx.free()
                _SOFTWARE_GL = any(k in name.lower() for k in SOFTWARE_RENDERERS)
            except Exception:
                _SOFTWARE_GL = False
    return _SOFTWARE_GL


# ---------------------------------------------------------------- the camera
@dataclass
class Camera:
    """A named model camera, or a free camera that follows a body from behind."""
    name: str | None = "track"
    body: int = 1
    distance: float = 2.6
    azimuth: float = 200.0
    elevation: float = -22.0

    def resolve(self, model) -> "mujoco.MjvCamera | str":
        if self.name is not None and mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA,
                                                       self.name) >= 0:
            return self.name
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.distance = self.distance
        cam.azimuth = self.azimuth
        cam.elevation = self.elevation
        return cam


class FrameRenderer:
    """Draws frames of a model whose soil is mirrored by a height field.

    ``frame(data, carpet)`` updates and uploads the height field, then renders
    from the camera (the model's ``track`` camera if it has one, else a free
    camera following ``body``). A two-level soil (:func:`layout_for` with
    ``near``) has its fine window centred on ``body``, snapped to the coarse
    field's cells; the coarse field is masked down under the window (so it
    never shows through a rut) and uploaded only when it changed.

    ``effects``: shadows, mirror reflections and multisampling; None (auto)
    keeps them on a GPU and drops them on a software rasteriser
    (:func:`software_gl`), where they cost 2-3x the frame; ruts still show by
    the low sun's shading."""

    def __init__(self, model, width: int = 640, height: int = 480, camera: str | None = "track",
                 body: int = 1, effects: bool | None = None):
        self.model = model
        self.effects = (not software_gl()) if effects is None else bool(effects)
        samples = int(model.vis.quality.offsamples)
        try:
            if not self.effects:       # read once, when the context is made
                model.vis.quality.offsamples = 0
            self.renderer = mujoco.Renderer(model, height=int(height), width=int(width))
        except Exception as e:
            raise RuntimeError(
                f"cannot open an OpenGL context for rendering ({e}); headless machines "
                f"need MUJOCO_GL=egl (or osmesa) set before mujoco is first imported "
                f"(MUJOCO_GL is {os.environ.get('MUJOCO_GL')!r}), or run without video") from e
        finally:
            model.vis.quality.offsamples = samples
        if not self.effects:
            self.renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
            self.renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        self._cam_spec = Camera(camera, body)
        self.camera = self._cam_spec.resolve(model)
        self.body = int(body)
        self._near = None
        near = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_HFIELD, NEAR_HFIELD)
        if near >= 0:
            self._setup_near(near)

    def _setup_near(self, hn: int) -> None:
        m = self.model
        hf = _hfield_id(m, HFIELD)
        g = _hfield_geom(m, hf)
        hx, hy = (float(a) for a in m.hfield_size[hf, :2])
        cx, cy, self._z0 = (float(a) for a in m.geom_pos[g])
        self._xs = np.linspace(cx - hx, cx + hx, int(m.hfield_ncol[hf]))
        self._ys = np.linspace(cy - hy, cy + hy, int(m.hfield_nrow[hf]))
        fx, fy = self._xs[1] - self._xs[0], self._ys[1] - self._ys[0]
        nhx, nhy = (float(a) for a in m.hfield_size[hn, :2])
        # window size in coarse cells, and fine samples across it
        self._cells = (int(round(2 * nhy / fy)), int(round(2 * nhx / fx)))
        self._near_n = (int(m.hfield_nrow[hn]), int(m.hfield_ncol[hn]))
        self._near = hn
        self._far = hf
        self._near_geom = _hfield_geom(m, hn)
        self._near_centre = m.geom_pos[self._near_geom, :2].copy()
        self._far_sent = None

    def _update_two_level(self, data, carpet) -> None:
        m, (cy, cx) = self.model, self._cells
        z, x, y = _source(carpet)
        xs, ys = self._xs, self._ys
        px, py = (float(a) for a in data.xpos[self.body][:2])
        # the window's first coarse column / row, the body at its centre
        i0 = int(np.clip(round((px - xs[0]) / (xs[1] - xs[0]) - cx / 2), 0, len(xs) - 1 - cx))
        j0 = int(np.clip(round((py - ys[0]) / (ys[1] - ys[0]) - cy / 2), 0, len(ys) - 1 - cy))
        far = resample(z, x, y, xs, ys)
        # under the window the coarse field drops to its bottom, out of sight;
        # the window's edge lines keep their heights, shared with the window
        far[j0 + 1:j0 + cy, i0 + 1:i0 + cx] = self._z0
        v = _write(m, self._far, far, self._z0)
        if self._far_sent is None or not np.array_equal(v, self._far_sent):
            upload_hfield(m, self.renderer, self._far)
            self._far_sent = v
        nr, nc = self._near_n
        xn = np.linspace(xs[i0], xs[i0 + cx], nc)
        yn = np.linspace(ys[j0], ys[j0 + cy], nr)
        _write(m, self._near, resample(z, x, y, xn, yn), self._z0)
        upload_hfield(m, self.renderer, self._near)
        self._near_centre = np.array([0.5 * (xn[0] + xn[-1]), 0.5 * (yn[0] + yn[-1])])

    def _place_near(self) -> None:
        """Move the window's geom in the drawn scene (the model is untouched)."""
        scn = self.renderer.scene
        for k in range(scn.ngeom):
            gm = scn.geoms[k]
            if gm.objtype == mujoco.mjtObj.mjOBJ_GEOM and gm.objid == self._near_geom:
                gm.pos[:2] = self._near_centre
                return

    def frame(self, data, carpet=None) -> np.ndarray:
        if carpet is not None:
            if self._near is None:
                update_hfield(self.model, carpet, self.renderer)
            else:
                self._update_two_level(data, carpet)
        cam = self.camera
        if isinstance(cam, mujoco.MjvCamera):
            cam.lookat[:] = data.xpos[self.body]
        self.renderer.update_scene(data, camera=cam)
        if self._near is not None:
            self._place_near()
        return self.renderer.render()

    def close(self) -> None:
        self.renderer.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


# ------------------------------------------------------------------- pictures
def _figure(w, h):
    from matplotlib.figure import Figure
    return Figure(figsize=(w, h), dpi=110)


def _signed_norm(a):
    from matplotlib.colors import TwoSlopeNorm
    lo = min(float(np.nanmin(a)), -0.1)
    hi = max(float(np.nanmax(a)), 0.1)
    return TwoSlopeNorm(vmin=lo, vcenter=0.0, vmax=hi)


def plot_rut_depth(path, carpet, trajectory=None, wheel_tracks=None, section_x=None,
                   title=None) -> None:
    """False-colour maps of the soil's sinkage and plastic deformation [mm]
    over the grid (axes in m), with the rover's path (``trajectory`` (T, 2+)
    of x, y) and wheel tracks ((W, T, 2+)) overlaid; a 2D chain is drawn as
    its strip plus a profile."""
    m = carpet.model
    sink = carpet.sinkage() * 1e3
    plast = carpet.plastic_deformation() * 1e3
    x0, x1 = m.x[0] - m.dx / 2, m.x[-1] + m.dx / 2
    if m.dims == 3:
        y0, y1 = m.y[0] - m.dy / 2, m.y[-1] + m.dy / 2
    else:
        y0, y1 = m.y[0] - m.dy / 2, m.y[0] + m.dy / 2
    aspect = (y1 - y0) / (x1 - x0)
    fw = 11.0
    if m.dims == 3:
        ph = min(max(fw * 0.8 * aspect, 1.6), 6.0)
        fig = _figure(fw, 2 * ph + 1.3)
        axes = fig.subplots(2, 1, sharex=True)
        panels = ((sink, "sinkage [mm]", "RdBu_r",
                   "sinkage: rest surface minus surface now (+ down, − heave)"),
                  (plast, "plastic [mm]", "viridis",
                   "plastic deformation: permanent compaction + excavation"))
    else:
        fig = _figure(fw, 5.0)
        axes = fig.subplots(3, 1, sharex=True, gridspec_kw=dict(height_ratios=(1, 1, 2)))
        panels = ((sink, "sinkage [mm]", "RdBu_r", "sinkage (+ down, − heave)"),
                  (plast, "plastic [mm]", "viridis", "plastic deformation"))
    for ax, (a, label, cmap, what) in zip(axes, panels):
        signed = cmap == "RdBu_r" and float(a.min()) < -0.05 * max(float(a.max()), 1e-9)
        if cmap == "RdBu_r" and not signed:
            cmap = "magma_r"                   # no heave worth a diverging scale
        norm = _signed_norm(a) if signed else None
        kw = dict(vmin=0.0, vmax=max(float(a.max()), 0.1)) if norm is None else dict(norm=norm)
        im = ax.imshow(a, origin="lower", extent=(x0, x1, y0, y1), cmap=cmap,
                       aspect="equal" if m.dims == 3 else "auto", interpolation="nearest", **kw)
        cb = fig.colorbar(im, ax=ax, fraction=0.04, pad=0.01)
        cb.set_label(label)
        ax.set_title(what, fontsize=8, loc="left")
        if trajectory is not None and len(trajectory):
            t = np.asarray(trajectory)
            ax.plot(t[:, 0], t[:, 1] if m.dims == 3 else np.zeros(len(t)), color="k", lw=1.2,
                    label="rover path (root body)")
            ax.plot(t[0, 0], t[0, 1] if m.dims == 3 else 0.0, "o", color="k", ms=4)
            ax.plot(t[-1, 0], t[-1, 1] if m.dims == 3 else 0.0, ">", color="k", ms=5)
        if wheel_tracks is not None and m.dims == 3:
            for w in np.asarray(wheel_tracks):
                ax.plot(w[:, 0], w[:, 1], color="k", lw=0.6, ls=":", alpha=0.8)
        if section_x is not None:
            ax.axvline(section_x, color="m", lw=0.9, ls="--", label=f"section x = {section_x:.2f} m")
        ax.set_ylabel("y [m]")
        ax.set_xlim(x0, x1)
    axes[0].legend(loc="upper left", fontsize=7, framealpha=0.7)
    if m.dims == 2:
        ax = axes[2]
        ax.plot(m.x, sink[0], label="sinkage", color="C3")
        ax.plot(m.x, plast[0], label="plastic deformation", color="C2")
        ax.axhline(0.0, color="0.5", lw=0.6)
        ax.invert_yaxis()
        ax.set_ylabel("[mm] (down ↓)")
        ax.legend(fontsize=7)
    axes[-1].set_xlabel("x [m]")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path)


def plot_rut_section(path, carpet, x=None, wheel_bands=None, title=None) -> dict:
    """Cross-section of the soil surface across the rut at ``x`` [m] (3D:
    surface vs y; 2D: the chain's profile along x), before (the rest
    surface) and after (the current surface), heights in mm; ``wheel_bands``
    is a list of (ymin, ymax) where wheels passed. Returns the section data."""
    m = carpet.model
    rest = m.rest_z[-1]
    surf = carpet.surface()
    fig = _figure(8.0, 3.8)
    ax = fig.subplots()
    if m.dims == 3:
        xq = float(np.mean(m.x)) if x is None else float(x)
        i = int(np.clip(round((xq - m.x[0]) / m.dx), 0, m.nx - 1))
        s, before, after = m.y, rest[:, i] * 1e3, surf[:, i] * 1e3
        ax.set_xlabel("y [m]  (across the rut)")
        where = f"x = {m.x[i]:.2f} m"
        xq = float(m.x[i])
    else:
        s, before, after = m.x, rest[0] * 1e3, surf[0] * 1e3
        ax.set_xlabel("x [m]  (along the chain)")
        where = "the 2D chain (along x)"
        xq = None
    if wheel_bands:
        for k, (a, b) in enumerate(wheel_bands):
            ax.axvspan(a, b, color="0.85", zorder=0, label="wheel passes" if k == 0 else None)
    ax.fill_between(s, after, before, where=after < before, color="C1", alpha=0.35,
                    label="removed (rut)", interpolate=True)
    ax.fill_between(s, after, before, where=after > before, color="C0", alpha=0.35,
                    label="heaved", interpolate=True)
    ax.plot(s, before, "--", color="0.3", lw=1.0, label="before (rest surface)")
    ax.plot(s, after, "-", color="C3", lw=1.5, label="after")
    if wheel_bands and m.dims == 3:
        lo = min(b[0] for b in wheel_bands) - 0.3
        hi = max(b[1] for b in wheel_bands) + 0.3
        ax.set_xlim(max(lo, float(s[0])), min(hi, float(s[-1])))
        sel = (s >= lo) & (s <= hi)
        if sel.any():
            zlo = float(min(before[sel].min(), after[sel].min()))
            zhi = float(max(before[sel].max(), after[sel].max()))
            pad = 0.08 * max(zhi - zlo, 1.0)
            ax.set_ylim(zlo - pad, zhi + pad)
    ax.set_ylabel("surface height [mm]")
    ax.legend(fontsize=7, loc="lower right")
    depth = float(np.max(before - after))
    what = f"soil surface of {where}" if m.dims == 2 else f"soil section at {where}"
    ax.set_title((title + ": " if title else "") + f"{what}, deepest rut {depth:.1f} mm",
                 fontsize=9)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    return dict(x=xq, max_depth_mm=depth, max_heave_mm=float(np.max(after - before)))
