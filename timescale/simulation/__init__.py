"""The closed loop as generated C and its runs: the loop's data layout
(:mod:`.loop_data`), the step and its plain-Python twin (:mod:`.closed_loop`), runs and
scenario files (:mod:`.run`, :mod:`.scenario`), path error and the other metrics
(:mod:`.metrics`), and Algorithm 3's loop (:mod:`.adaptive`).

May import: :mod:`timescale.online` and everything below it.
"""
