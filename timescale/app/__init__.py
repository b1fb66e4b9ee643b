"""What a user runs: the command line (:mod:`.cli`), the paper's case end to end
(:mod:`.paper`) and the figures (:mod:`.plotting`).

May import: everything.
"""
