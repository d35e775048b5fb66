"""mjsoil: vehicles on loose soil, in MuJoCo.

A plastic-carpet particle soil (Chanclou, Luciani, Habibi, *Physical Models of
Loose Soils Dynamically Marked by a Moving Object*) in numpy + numba,
co-simulated with MuJoCo's rigid rovers.
"""
__version__ = "0.1.0"
