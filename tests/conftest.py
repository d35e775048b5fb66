"""Test session setup: headless OpenGL must be chosen before mujoco is first
imported by any test module."""
import os

os.environ.setdefault("MUJOCO_GL", "egl")
