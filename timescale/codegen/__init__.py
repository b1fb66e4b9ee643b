"""Generated C: CasADi functions compiled into shared libraries, cached on disk
(``$TIMESCALE_CACHE_DIR``, private folders; each library checked against the SHA-256
recorded when it was built before it is loaded: :mod:`.cache`) and loaded
(:mod:`.compile`, with CasADi's runtime helpers patched by :mod:`.patches`), and
evaluated for one point, a batch or a scan (:mod:`.native`: the one evaluator;
:mod:`.batch`: numpy shapes in and out).

May import: :mod:`timescale.errors`, :mod:`timescale.tolerances`,
:mod:`timescale.progress` (nothing of the pipeline: every stage compiles through it).
"""
