"""Upper bounds on what a user may ask for, in one documented place.

Every input that sizes an allocation or a loop (a grid, a number of steps, rows of a
CSV, cases of a sweep, the size of a generated C file) is checked against one of these
before any work starts; a value beyond it is refused with a clean error (exit 2) that
names the value and the bound.  The bounds are far above any real use (each says what
it admits) and far below what would exhaust the machine.  Numerical tolerances live in
:mod:`timescale.tolerances`; these are sizes.
"""

from __future__ import annotations

# -- files read: CSV, TOML, URDF ------------------------------------------------------

# -- values of the command line and of scenarios --------------------------------------

# -- plan files and the exported C ----------------------------------------------------

# -- closed-loop runs and sweeps -------------------------------------------------------
