"""The validation battery (issue #11): the soil measured through the same
contact a MuJoCo body feels, against terramechanics references.

Each suite is a module of this package with one entry point,
``run(preset, *, quick=False, progress=None) -> (list[Check], list[Curve])``
(:mod:`.result`): it builds real MuJoCo rigs, attaches the soil with
:func:`mjsoil.attach`, loads them as the reference assumes (quasi-statically
for static sinkage) and compares. ``mjsoil validate`` (:mod:`.report`) runs
the suites per preset and writes ``docs/validation.md`` with a pass/fail
line per check and the plots.

Suites (module: what it checks):

- ``static``: plates (discs, strips) and a rigid wheel loaded quasi-statically
  on a slider, against Bekker's plate law and the wheel's arc integral;
  convergence with the cell size;
- ``wheel``: a single wheel on a carriage, towed and driven at prescribed
  slip, against Bekker's rolling sinkage, compaction resistance and the
  Wong–Reece solution; slip sinkage, grousers, multi-pass;
- ``feet``: small indenters (sphere and capsule feet) against Bekker's
  estimate and the bearing capacity; never below the substratum;
- ``bulldozing``: the volume a wheel displaces kept in its berms;
- ``slope``: slopes that hold, blocks that slide by ½at², momentum balance.
"""
SUITES = ("static", "wheel", "feet", "bulldozing", "slope")
