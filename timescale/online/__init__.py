"""The on-line side of the paper: the primary controllers ``tau = b1 s'' + b2``
(:mod:`.controllers`), the bounds and Algorithms 1 and 2 (:mod:`.scaling`), the reference
profile the loop follows (:mod:`.reference_profile`), and Algorithm 3's estimator
(:mod:`.error_model`: what it estimates; :mod:`.estimation`: how, its loop in
``rls_kernel.c``).

May import: :mod:`timescale.planning` (the profile it follows) and everything below it.
"""
