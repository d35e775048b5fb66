"""Particle agglomerates (paper §4): grains as point masses with thresholded
collisions and cohesive profiles, variable topology.

- :mod:`~mjsoil.grains.params`: :class:`GrainParams` (SI, with the mapping
  from grain size, density, cohesion and friction angle) and the pair laws;
- :mod:`~mjsoil.grains.agglomerate`: :class:`Agglomerate`, the grains in a
  box with floor and walls, stepped by symplectic Euler;
- :mod:`~mjsoil.grains.presets`: a cohesionless sand and the three
  agglomerates of §4.2 (``presets.names()``, ``presets.get(name)``);
- :mod:`~mjsoil.grains.pile`: a cohesionless heap's angle of repose (the
  lifted-cylinder and funnel tests, the flanks' fit);
- :mod:`~mjsoil.grains._kernel`: the numba kernels on raw arrays.
"""
from .agglomerate import Agglomerate
from .params import GrainParams
from . import pile, presets


__all__ = ["Agglomerate", "GrainParams", "pile", "presets"]
