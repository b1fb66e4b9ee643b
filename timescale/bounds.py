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

#: The largest plan file (``.npz``, bytes) timescale reads: its size on disk, and the sum
#: of its arrays' sizes as their headers declare them, both checked before any array is
#: read (a compressed member cannot expand past it).  A plan of 1000 cells is 0.5 MB
#: (lab2) to 1.3 MB (Panda), about 1 KB per cell for 7 joints (the joint table is most of
#: it); 256 MB holds the largest plan the exported C admits (2^17 cells, below) twice over.
PLAN_FILE_MAX_BYTES: int = 256 * 2**20

#: The largest ``timescale_online.c`` export-c writes (bytes); estimated from the table
#: sizes before any code is generated, and checked on the text itself before anything is
#: written.  The plan's tables are most of the file, about 20 bytes per double (8 doubles
#: per cell of the profile table, a power of two >= the cells, twice the grid with
#: --algorithm alg3): a 1000-cell lab2 plan exports 0.32 MB (alg2) or 0.41 MB (alg3).
#: 32 MB admits a profile table of 2^17 cells (20 MB), 100 times the default grid; gcc
#: -O2 compiles a 20 MB export in 19 s and 310 MB of memory (measured), so 32 MB in about
#: 30 s and 0.5 GB, where the audit's 325 MB (grid 10^6) did not compile in 4 GB.
EXPORT_MAX_C_BYTES: int = 32 * 2**20

#: The largest grid (the planner's number of cells) a plan file's metadata may name: what
#: the C file admits (a profile table of 2^17 cells is 20 MB; with --algorithm alg3 the
#: table holds twice the grid, so a plan at this grid is refused by the file size, with
#: the sizes named).  Checked before the grid sizes anything.
EXPORT_MAX_GRID: int = 2**17

# -- closed-loop runs and sweeps -------------------------------------------------------
