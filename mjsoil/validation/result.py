"""What a validation suite returns: checks (one number against its
reference, with the tolerance the reference allows) and curves (a simulated
series and its reference on the same axes, for the report's plots)."""
from __future__ import annotations

import math
from dataclasses import dataclass, field


@dataclass(frozen=True)
class Check:
    """One measured quantity against its reference.

    ``group``: the experiment ("plate", "static wheel", ...); ``case``: its
    settings in words ("disc r=0.05 m, 40 kPa, cell 1 cm"); ``preset``: the
    soil; ``metric``: the quantity with its unit ("sinkage [mm]"); ``sim``,
    ``ref``: simulated and reference values in that unit; ``tol``: the
    allowed error, relative (``rel=True``: |sim/ref - 1| <= tol) or absolute
    (|sim - ref| <= tol, in the metric's unit); ``reference``: where ``ref``
    comes from ("Bekker plate law").
    """

    group: str
    case: str
    preset: str
    metric: str
    sim: float
    ref: float
    tol: float
    rel: bool = True
    reference: str = ""

    @property
    def error(self) -> float:
        """Relative (``rel``) or absolute error of ``sim`` against ``ref``."""
        if self.rel:
            return self.sim / self.ref - 1.0 if self.ref != 0 else math.inf
        return self.sim - self.ref

    @property
    def passed(self) -> bool:
        e = self.error
        return math.isfinite(e) and abs(e) <= self.tol


@dataclass(frozen=True)
class Curve:
    """A simulated series against its reference, drawn on one plot.

    ``plot``: the plot's file stem (curves with the same stem share a plot,
    e.g. ``"driven_wheel_dry_sand"``); ``title``, ``xlabel``, ``ylabel``
    with units; ``label``: this series' legend; ``x``, ``y``: simulated
    points; ``x_ref``, ``y_ref``: the reference (a line), may be empty;
    ``ref_style``: its matplotlib line style ("--" for a second reference
    shown for comparison; such a curve may have no points of its own).
    """

    plot: str
    title: str
    xlabel: str
    ylabel: str
    label: str
    x: tuple
    y: tuple
    x_ref: tuple = field(default=())
    y_ref: tuple = field(default=())
    ref_label: str = ""
    ref_style: str = "-"
