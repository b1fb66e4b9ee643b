"""The on-line step, and Algorithm 3's estimator and re-planner, as self-contained C99 for
a real controller (``timescale export-c``: :mod:`.step`, :mod:`.estimator`,
:mod:`.replanner` with ``replan.c``), from a saved plan (:mod:`.plan_file`).

May import: :mod:`timescale.simulation` (the step's graph) and everything below it.
"""
