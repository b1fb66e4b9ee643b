"""The closed loop as generated C and its runs: what a loop is (:mod:`.loop_config`), its
data tables (:mod:`.loop_data`), the step (:mod:`.closed_loop`) and its plain-Python twin
(:mod:`.twin`), runs and
scenario files (:mod:`.run`, :mod:`.scenario`), path error and the other metrics
(:mod:`.metrics`), and Algorithm 3's loop (:mod:`.adaptive`).

May import: :mod:`timescale.online` and everything below it.
"""
