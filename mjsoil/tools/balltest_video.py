"""Videos of the ball test's three regimes (paper §4.2): ``mjsoil balltest
--video``.

One load cycle of :func:`mjsoil.tools.balltest.load_test` per regime on the
2D bed of ``agglomerate_2b`` (the slab of the 2D table in
``docs/agglomerates.md``): a light load that the bed gives back (elastic), a
heavier one that leaves a dent (plastic) and one that goes through (sinking);
the loads are the 2D table's (its measured regimes). Each is rendered by
MuJoCo (``MUJOCO_GL=egl``): the ball is the model's own sphere, the grains are
spheres added to the drawn scene each frame (``mjvGeom``, visual only),
coloured by their speed. The film runs slowed down (:data:`SLOW` times), so a
0.65 s cycle lasts a few seconds; a still PNG of each, at the end of the
hold, goes with it.
"""
from __future__ import annotations

import os
import pathlib

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from . import balltest as B  # noqa: E402

#: (regime, preset, load [N]) filmed; the loads of the 2D table whose regime it measured
REGIMES = (("elastic", "agglomerate_2b", 0.342), ("plastic", "agglomerate_2b", 0.827),
           ("sinking", "agglomerate_2b", 1.286))
#: frames per second of the film and how many times slower than real time it runs
FPS, SLOW = 30, 6.0
#: frame size [px]
SIZE = (480, 320)


class Recorder:
    """Called at every physics step (``load_test(frames=...)``): every
    ``1/(FPS SLOW)`` s of simulated time it draws a frame — the model (the
    ball) plus one sphere per grain — and appends it to the writer; it keeps
    the frame nearest ``still_t`` [s] as the still."""

    def __init__(self, writer, still_t: float):
        self.writer = writer
        self.still_t = still_t
        self.still = None
        self._next = 0.0
        self._renderer = None
        self._cam = None

    def _setup(self, model, ag):
        n = ag.n + 10
        self._renderer = mujoco.Renderer(model, height=SIZE[1], width=SIZE[0], max_geom=n)
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        x, y = B._centre(ag)
        cam.lookat[:] = (x, y, 0.6 * B.DEPTH)
        cam.distance = 0.2
        cam.azimuth, cam.elevation = 90.0, -5.0     # along +y, onto the x–z slab
        self._cam = cam

    def __call__(self, model, data, ag, t):
        if t + 1e-12 < self._next:
            return
        self._next += 1.0 / (FPS * SLOW)
        if self._renderer is None:
            self._setup(model, ag)
        r = self._renderer
        r.update_scene(data, camera=self._cam)
        scn = r.scene
        speed = np.linalg.norm(ag.vel, axis=1)
        c = np.clip(speed / 0.05, 0.0, 1.0)             # 0 .. 5 cm/s: sand -> white
        eye = np.eye(3).ravel()
        for i in range(ag.n):
            if scn.ngeom >= scn.maxgeom:
                break
            p = ag.pos[i]
            pos = np.array([p[0], 0.0, p[1]]) if ag.dims == 2 else p
            rgba = np.array([0.80 + 0.2 * c[i], 0.65 + 0.35 * c[i], 0.35 + 0.65 * c[i], 1.0],
                            np.float32)
            mujoco.mjv_initGeom(scn.geoms[scn.ngeom], mujoco.mjtGeom.mjGEOM_SPHERE,
                                np.full(3, ag.rad[i]), pos, eye, rgba)
            scn.ngeom += 1
        img = r.render()
        self.writer.append_data(img)
        if self.still is None or abs(t - self.still_t) < abs(self._still_at - self.still_t):
            self.still, self._still_at = img.copy(), t

    _still_at = np.inf


def regime_videos(folder, seed: int = 0) -> list:
    """The three films and their stills into ``folder``; returns the paths."""
    try:
        import imageio.v2 as imageio
    except ImportError as e:
        raise ValueError("the video needs imageio and imageio-ffmpeg "
                         "(pip install 'mjsoil[video]')") from e
    folder = pathlib.Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    hold_end = B.PHASES[0] + B.PHASES[1]
    files, beds = [], {}
    for regime, preset, load in REGIMES:
        if preset not in beds:
            beds[preset] = B.settled_bed(preset, seed)
        ag = beds[preset]
        mp4 = folder / f"balltest_{regime}.mp4"
        w = imageio.get_writer(str(mp4), fps=FPS, codec="libx264", quality=7,
                               macro_block_size=16)
        rec = Recorder(w, hold_end)
        try:
            row = B.load_test(ag, load, frames=rec)
        finally:
            w.close()
        png = folder / f"balltest_{regime}.png"
        imageio.imwrite(str(png), rec.still)
        print(f"{regime}: {preset} under {load:.3g} N: penetration "
              f"{row['penetration'] * 1e3:.2f} mm, regime measured {row['regime']}", flush=True)
        files += [mp4, png]
    return files
