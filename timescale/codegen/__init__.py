"""Generated C: CasADi functions compiled into shared libraries, cached on disk
(``$TIMESCALE_CACHE_DIR``, private folders), loaded and evaluated for one point, a batch or
a scan (:mod:`.compile`, :mod:`.batch`).

May import: :mod:`timescale.errors`, :mod:`timescale.tolerances` (nothing of the pipeline:
every stage compiles through it).
"""
