"""Speed against error, the report (not a test: its costs are timings,
DESIGN §7): a thin front of :mod:`mjsoil.tools.tradeoff`, the same as
``python -m mjsoil tradeoff``. Writes docs/speed_vs_error.md, the Pareto
PNGs, docs/tradeoff_runs.json and (without --quick) the accuracy table that
``attach(accuracy=)`` reads; prints each run's thread-CPU cost per simulated
second as it goes.

    python bench/bench_tradeoff.py [--quick] [--scenes wheel,rover,climb,paper]
                                   [--workers 1] [--out docs]
"""
from __future__ import annotations

import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
from mjsoil.tools.cli import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main(["tradeoff", *sys.argv[1:]]))
