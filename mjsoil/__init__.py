"""mjsoil: vehicles on loose soil, in MuJoCo.

A plastic-carpet particle soil (Chanclou, Luciani, Habibi, *Physical Models of
Loose Soils Dynamically Marked by a Moving Object*) in numpy + numba,
co-simulated with MuJoCo's rigid rovers.
"""
import os as _os

# headless rendering: EGL must be chosen before mujoco is first imported
_os.environ.setdefault("MUJOCO_GL", "egl")

__version__ = "0.1.0"


def _register_envs() -> None:
    """Register ``LooseSoilRover-v0`` with Gymnasium (once; importing the env
    module is deferred to ``gymnasium.make``)."""
    try:
        import gymnasium
    except ImportError:            # the soil library works without gymnasium
        return
    if "LooseSoilRover-v0" not in gymnasium.registry:
        gymnasium.register(id="LooseSoilRover-v0",
                           entry_point="mjsoil.envs.rover_env:LooseSoilRoverEnv",
                           max_episode_steps=400)    # 20 s at the default 20 Hz


_register_envs()
