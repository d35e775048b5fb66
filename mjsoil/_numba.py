"""The package's one numba policy.

Every kernel in mjsoil is compiled through :func:`njit` below, so cache,
error model and threading are decided here and nowhere else.

- ``cache=True``: compiled code is written next to the module, or under
  ``NUMBA_CACHE_DIR`` when set (CI and read-only installs set it).
- ``error_model="numpy"``: division by zero gives inf/nan instead of raising,
  which lets loops vectorise; the carpet checks for divergence explicitly.
- serial kernels only: ``parallel=True`` oversubscribes under SB3's
  SubprocVecEnv workers, and a fork after a threaded call kills the child.
"""
from __future__ import annotations

import numba

_OPTIONS = dict(cache=True, error_model="numpy", nogil=True)


def njit(*args, **kwargs):
    """``numba.njit`` with the package policy (kwargs override it)."""
    opts = dict(_OPTIONS)
    opts.update(kwargs)
    if args and callable(args[0]) and len(args) == 1:
        return numba.njit(**opts)(args[0])
    return numba.njit(*args, **opts)
