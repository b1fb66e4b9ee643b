"""Robustness sweeps over plants and settings on Dask: the spec (:mod:`.spec`), one case
(:mod:`.case`), the campaign with its resumable results (:mod:`.campaign`) and the report
(:mod:`.report`).

May import: :mod:`timescale.simulation` and everything below it.
"""
