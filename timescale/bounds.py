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

#: Bytes read of a file a user gives (a waypoint CSV, a scenario or sweep spec, a URDF)
#: before it is refused.  The shipped files are 0.3-34 kB (talos_arm's URDF is the
#: largest); 16 MiB admits a URDF 500 times that, and a CSV of CSV_MAX_ROWS waypoints of
#: CSV_MAX_COLUMNS joints at 6 significant digits.
INPUT_FILE_MAX_BYTES = 16 * 2**20

#: Waypoints (data rows) of a CSV path.  The shipped paths have 5; the spline through
#: them is solved in O(K) (a tridiagonal system), and the planner meets every knot as a
#: candidate switch point: 10 000 waypoints plan in seconds.
CSV_MAX_ROWS = 10_000

#: Columns (joints) of a CSV path: the shipped robots have 2 to 9 joints; 256 admits
#: any arm and any humanoid with its hands.
CSV_MAX_COLUMNS = 256

#: Characters of one CSV cell: a double written in full (``repr``) takes at most 24;
#: 100 admits padding and long exponents, and refuses the megabyte of digits that would
#: otherwise be parsed as one number.
CSV_CELL_MAX_CHARS = 100

#: Size of a waypoint's coordinates (rad or m, or a built-in robot's units): the shipped
#: paths lie within 3; beyond 1e12 a number is a typo, and the spline's differences and
#: squares of it come near overflow.
WAYPOINT_MAX = 1e12

#: Size of a URDF's masses (kg), inertias (kg m^2) and origins (m, and their rotations):
#: the shipped arms' lie below 10; beyond 1e12 a number is a typo, and the dynamics'
#: products of four of them (m l^2 s'^2) come near overflow.
URDF_NUMBER_MAX = 1e12

#: Levels of tables and arrays in a TOML file (a scenario, a sweep spec, a built-in
#: robot): the shipped files nest 3 deep (the file, a table, a list) or 4 (a list of
#: 3-vectors in a sweep axis); Python's TOML parser recurses once per level and fails
#: near 300.
TOML_MAX_NESTING = 16

# -- values of the command line and of scenarios --------------------------------------

#: Size of any number of a scenario or sweep axis (a gain, a torque, a scale, a time):
#: the shipped ones lie between 1e-4 and 2500; beyond 1e12 a number is a typo, and its
#: squares in the metrics and the integrator overflow (a 1e308 N m disturbance gave NaN
#: metrics).
SCENARIO_NUMBER_MAX = 1e12

#: Cells of a phase-plane plan (``plan --grid``, a scenario's ``[planner] grid``).  The
#: default is 1000; 10^5 cells plan in about 5 s (lab2) to 15 s (ur5), and the memory
#: grows linearly with them.
PHASE_PLANE_MAX_GRID = 100_000

#: Cells of a direct-collocation plan: IPOPT's work grows faster than linearly (ur5:
#: 1.2 s at the default 400 cells, 7 s at 2000); 5000 admits twelve times the default.
COLLOCATION_MAX_GRID = 5_000

#: The two above by method name, as ``plan(method=...)`` spells it.
MAX_GRID = {"phase-plane": PHASE_PLANE_MAX_GRID, "collocation": COLLOCATION_MAX_GRID}

#: Bytes of constraint rows a :class:`~timescale.planning.constraints.PathConstraints`
#: keeps, by the exact ``s`` they were evaluated at, so that no point is evaluated twice
#: (the certification's extra points and the zero-inertia checks re-read the sub-grid's).
#: A default plan keeps 5-15 MB (ur5, panda: 20-40 k points of 300-600 bytes); past the
#: bound the memo starts afresh (the same numbers, evaluated again), and a batch larger
#: than it is not kept at all (a grid of 10^5 cells: 800 k points, about 300 MB).
ROW_MEMO_MAX_BYTES = 256 * 2**20

#: Points of ``timescale project --grid`` (a table printed row by row, or ``--out`` CSV):
#: the default is 11; 10^5 rows are far more than a plot needs.
PROJECT_MAX_POINTS = 100_000

#: Rows of ``plan --out FILE.csv``: traversal time / ``--dt``.  The shipped plans take 1
#: to 4 s, 1000 to 4000 rows at the default 1 ms; 10^6 rows (a 1000 s motion at 1 ms, or
#: 1 us steps of a 1 s one) are about 100 MB of text for a 2-joint robot.
TRAJECTORY_CSV_MAX_ROWS = 1_000_000

#: RK4 steps of the plant per sample (a sampled scenario's ``[simulation] substeps``):
#: each is unrolled in the generated C step, so its size grows with them.  The shipped
#: experiment uses 17; 1000 admits a plant step of 17 us under a 17 ms sample.
SUBSTEPS_MAX = 1_000

#: RK4 steps of one closed-loop run: ``duration / dt`` in continuous mode, times
#: ``substeps`` in sampled mode.  The shipped scenarios take 8000 to 12 000; 10^6 is a
#: 1000 s run at the shipped 1 ms step, whose traces take about 0.6 GB for a 7-joint
#: arm (the run stops at the end of the path; ``duration`` is the most it may take).
SIMULATION_MAX_STEPS = 1_000_000

#: Algorithm 3's estimate-and-re-plan rounds in one run: ``duration / period`` (one a
#: sample at most).  The shipped runs make 160 (8 s at 50 ms) and 300; a round costs
#: milliseconds (lab2 at one a sample: 36 s for a 3 s run), so 10^4 is a few minutes.
ADAPTATION_MAX_ROUNDS = 10_000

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

#: Cases of one sweep (the product of the grid axes' sizes, or a random sample's count
#: times its crossed values), counted before any case is built.  The shipped sweeps have
#: 144 and 180; 10^6 cases of a second each are 6 days on 2 workers.
SWEEP_MAX_CASES = 1_000_000

#: Worker processes of a local Dask cluster (``sweep --workers``), per core of this
#: machine: each is a Python process with the compiled loop (about 150-300 MB); more than
#: a few per core only queue for the cores (a billion workers hung the command).
SWEEP_MAX_WORKERS_PER_CORE = 4
