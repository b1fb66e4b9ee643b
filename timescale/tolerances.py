"""Numerical tolerances used across timescale, in one documented place.

Each constant says what it measures and in which unit.  Code imports the
constant instead of writing the number.
"""

from __future__ import annotations

#: Two consecutive spline waypoints closer than this (joint-space Euclidean
#: distance, rad or m) are treated as duplicates: the path would not move.
DUPLICATE_WAYPOINT_DISTANCE: float = 1e-12

#: Slack allowed when checking a path against the joint position limits
#: (rad or m), so that a waypoint exactly on a limit is accepted.
POSITION_LIMIT_SLACK: float = 1e-9

#: A path evaluated on more points than this at once is compiled to C first
#: (cached on disk); smaller batches run in CasADi's virtual machine.  (A run's
#: metrics evaluate the path about ten times on every recorded state: in the VM that
#: is 1.3 ms per call for a 3000-step lab2 run, in C 0.1 ms.)
COMPILE_PATH_ABOVE_POINTS: int = 1000

#: Number of points on which a path is sampled to check it against the joint
#: position limits between waypoints.
PATH_LIMIT_CHECK_POINTS: int = 2001

#: A mass-matrix eigenvalue below this (kg m^2 or kg) at a random configuration
#: means some joint moves no mass: forward dynamics would be singular.
MIN_MASS_MATRIX_EIGENVALUE: float = 1e-10

#: A constraint row whose ``|A_r(s)|`` is below this fraction of its largest
#: value along the path does not bound ``s''`` there (a zero-inertia point):
#: it bounds ``s'`` alone.
ZERO_INERTIA_RELATIVE: float = 1e-9

#: Largest ``s'^2`` searched for the maximum velocity curve (1/s^2): a path
#: speed above 1e6 1/s is treated as unbounded.
MVC_X_CAP: float = 1e12

#: A profile node whose ``s'^2`` is within this relative distance of the
#: maximum velocity curve touches it (a switch point).
MVC_TOUCH_RELATIVE: float = 1e-6

#: The dense re-check samples the plan on this many times the planner's cells
#: (uniform in ``s``), besides every node from both sides.
DENSE_CHECK_FACTOR: int = 10

#: ... and inside ``plan()``, where the certificate has already held every limit on the
#: planner's own points: no uniform points, only each profile cell's own and every node
#: from both sides (:mod:`timescale.planning.recheck` says why that suffices).
PLAN_CHECK_FACTOR: int = 0

#: A plan whose dense re-check finds a limit ratio above ``1 + DENSE_CHECK_TOLERANCE``
#: carries a warning saying so.
DENSE_CHECK_TOLERANCE: float = 1e-6

#: The phase-plane planner evaluates every limit on its own cubic cells at this many
#: points per grid cell (both ends from both sides included); even, so that the
#: cell middles, which the RK4 sweeps read, are among them.
CERTIFY_POINTS_PER_CELL: int = 8

#: A phase-plane profile is accepted when no limit ratio at those points exceeds
#: ``1 + CERTIFY_TOLERANCE``; elsewhere its cells are backed off.
CERTIFY_TOLERANCE: float = 1e-9

#: Back-off: a cell that exceeds a limit by ``e`` (relative) has that limit tightened
#: by ``BACKOFF_FACTOR * e`` over itself and ``BACKOFF_WINDOW`` grid cells either side,
#: falling to 0 over ``BACKOFF_RAMP`` more cells, and the sweeps run again, at most
#: ``BACKOFF_ROUNDS`` times.
BACKOFF_FACTOR: float = 2.0

#: The largest back-off (relative): a stretch the cubic cells cannot follow at full
#: speed may be planned down to 5 % of its limits, which slows it to a crawl; crawling
#: (``s'' ~ 0``, ``s'^2`` small) holds every limit that gravity alone does not exceed.
BACKOFF_MAX: float = 0.95

#: A phase-plane profile still over a limit by more than this (relative) when the rounds
#: run out is refused (:class:`~timescale.errors.NotAdmissibleError`): the issue's bound
#: on the exported trajectory; below it, the plan carries a warning with the excess.
NOT_ADMISSIBLE_ABOVE: float = 1e-6
BACKOFF_WINDOW: int = 1

#: A round backs off only the cells whose estimated time cost (relative to T,
#: :meth:`~timescale.planning.margins.Margins.cost`) adds up to at most this, the cheapest
#: first, and refines the others: backing off buys admissibility with time, refining buys
#: it for cells; a handful of rounds stays under 1e-5 of T.
BACKOFF_TIME_BUDGET: float = 2e-6

#: ``plan()`` warns when the time it hands out may lie more than this (relative) above
#: what a finer grid gives (``info["backoff"]["finer_grid_gain"]``, an upper estimate).
FINER_GRID_WARN_ABOVE: float = 1e-4
BACKOFF_RAMP: int = 4
#: A back-off's estimated slowdown reaches along the arc it lowers (forwards along a
#: forward arc, backwards along a backward one) at most this many first cell widths.
ARC_REACH: float = 16.0

#: Added to every excess that is backed off (relative): the margin's own slope makes
#: new errors of about a hundredth of it, which the cushion covers in the same round.
BACKOFF_CUSHION: float = 1e-7

#: A grid cell whose cubic overshoots a limit by more than this (relative) is split
#: rather than backed off (a finer cell follows the exact profile better: the overshoot
#: falls as h^3 on smooth arcs), into 2, 4 or 8 by the size of the overshoot (log_8 of
#: its ratio to this), while the
#: grid stays within ``REFINE_MAX_FACTOR`` times its first number of cells.
REFINE_ABOVE: float = 1e-4
REFINE_MAX_FACTOR: int = 8

#: ... counted from at least this many cells, so that a coarse grid (say 100) may still
#: refine where it must rather than back off whole stretches.
REFINE_MIN_BUDGET: int = 1000

#: An overshoot of the joint-velocity limit itself is refined from this size on.
REFINE_VELOCITY_ABOVE: float = 1e-7

#: A cell is halved at most this many times (a graded end cell already starts 2^-12
#: of a regular one), at most ``REFINE_MAX_LEVELS`` times in one round, and a slide
#: along the joint-velocity limit at most ``REFINE_SLIDE_DEPTH`` times (then backed off).
REFINE_MAX_DEPTH: int = 10
REFINE_MAX_LEVELS: int = 3
REFINE_SLIDE_DEPTH: int = 3
BACKOFF_ROUNDS: int = 24

#: An integration step is stiff when ``h * d(2 s''_bound)/dx < -STIFF_STEP``
#: (explicit RK4 is stable up to about 2.8); the sweep then takes an implicit
#: Euler step instead.
STIFF_STEP: float = 0.5

#: Illinois steps solving an implicit Euler step on its bracket ``[0, 2 max(x, cap)]``
#: (superlinear: 30 reach round-off from any bracket of the phase plane's scales).
IMPLICIT_SOLVE_STEPS: int = 30

#: Illinois (regula falsi) steps locating a zero-inertia point inside one
#: planner cell; it converges superlinearly: 5 steps agree with 30 to 1e-9 in s
#: on the ur5 and panda demo paths.
ZERO_CROSSING_STEPS: int = 5

#: Illinois steps locating a corner of the speed limit curve (where two joints' curves
#: cross) inside one planner cell: a slide past a corner node misplaced by d overshoots
#: the curve by about its change of slope times d, so the corner is wanted to round-off.
CORNER_STEPS: int = 12

#: The phase-plane grid is graded geometrically at both ends of the path
#: (cells of h/2, h/4, ..., h/2^levels), where the path starts or stops at rest.
END_GRADING_LEVELS: int = 12

#: Illinois steps locating where a forward arc meets a backward arc in a cell.
CROSSING_STEPS: int = 8

# -- on-line execution: the end of the path --------------------------------------------
#: A run has ended when the reference has arrived (``s = sf``, where it then rests with
#: ``s' = s'' = 0``) and the robot is within this distance of ``f(sf)`` in every joint
#: (rad or m), for ``execute()``, scenarios and the CLI alike.
END_TOLERANCE_Q: float = 1e-3

#: A run whose reference has arrived also ends when the robot has come to rest (every
#: joint slower than this, rad/s or m/s) outside END_TOLERANCE_Q: a model error can
#: leave a steady offset (computed torque has no integral action), and waiting for the
#: time limit would tell nothing more.
END_REST_SPEED: float = 1e-4

#: A reference that advances, over STALL_WINDOW seconds, by less than
#: STALL_SPEED_FRACTION of the profile's mean speed (path length / traversal time)
#: has stalled: the run ends there and says where, rather than creeping to the time
#: limit (seen: lab2 with a 1 kg payload, gamma down to 1e-10, s' = 0.06 for 17 s).
STALL_WINDOW: float = 1.0
STALL_SPEED_FRACTION: float = 0.01

#: A reference that comes to rest (``s' = 0``) within ``END_SNAP_STEPS * h^2 * |s''_n(sf)|``
#: of ``sf`` (``h`` the step) is put on ``sf``: a plan that stops at ``sf`` brakes to
#: ``s' = 0`` there, and the discrete secondary loop reaches ``s' = 0`` a few ``h^2 s''``
#: early, after which ``s''`` may not be negative (``s`` never decreases) and the law's
#: own ``s''`` is (seen: lab2 stalled 2.3e-6 short of ``sf``).
END_SNAP_STEPS: float = 10.0

#: A reference at rest whose ``f(s)`` lies within this of ``f(sf)`` in every joint (rad
#: or m) is put on ``sf`` too: near the end of a heavier plant's path the on-line bounds
#: may forbid any forward ``s''`` at rest (the tracking torque near its limit), and the
#: reference would wait there for good with the robot already at the end point (seen
#: in the paper-mass sweep: lab2 at +28 % mass, Algorithm 2, at rest 6e-5 short of
#: ``sf``, 2e-5 rad from ``f(sf)``).  A tenth of END_TOLERANCE_Q.
END_SNAP_Q: float = 1e-4

#: A simulated state beyond this magnitude (any of ``q, q', s, s', x_f``, in the joints'
#: units), or not finite, has diverged: no robot's joint or speed comes near it (the same
#: bound ts_set_model puts on a model's numbers), and the metrics' squared distances
#: stay finite below it (seen: a plant friction too stiff for RK4 at 1 ms reached
#: 3e291 rad one step before inf).
DIVERGED_MAGNITUDE: float = 1e12

#: The exported step (``ts_step``) refuses a measurement that moved farther since the last
#: accepted one than this factor times the joint's velocity bound allows in the time
#: between (or whose ``|q'|`` exceeds the factor times it): a robot at its velocity limit
#: moves ``v dt`` per sample, the factor leaves as much again for noise and for a plan a
#: little faster than the limit; a glitch of 1e4 rad moved lab2's reference to ``sf`` in
#: one sample (the header's ``TS_JUMP_FACTOR``, which a build may override).
MEASUREMENT_JUMP_FACTOR: float = 2.0

#: The closed-loop step holds the profile as data in a table padded to a power of two
#: of cells, at least this many (a plan of 1000 grid cells refines to 1000-2000).
PROFILE_MIN_CAPACITY: int = 2048

# -- comparisons inside the phase-plane planner ------------------------------------
#: Relative round-off: two numbers this close (relative) are equal to the planner -
#: a bound met with ``u_min <= u_max``, a sweep's step clamped to its cap, a node on a
#: path breakpoint, a speed at rest inside the path.
ROUND_OFF_RELATIVE: float = 1e-12

#: A node whose ``s'^2`` lies within this fraction of a curve counts as on it: of the
#: joint-velocity limit curve (a slide along it), of the backward curve (a cell that
#: starts on it), of the start and end speeds the sweeps must meet; and a crossing
#: within this fraction of a cell from its end is at the end (no new cell).
ON_CURVE_RELATIVE: float = 1e-9

#: The MVC counts as zero inside the path (no motion possible) below this fraction of
#: its largest value (or of 1).
MVC_ZERO_RELATIVE: float = 1e-14

#: An extra grid node (a zero-inertia point) closer than this fraction of a cell to
#: another node is dropped: it would make a degenerate cell.
GRID_MIN_GAP: float = 1e-3

#: A profile whose cubic cells fall to this fraction of its largest ``s'^2`` inside the
#: path stands still there (its traversal time unbounded): it is never handed out.
STANDSTILL_RELATIVE: float = 1e-12
#: ... the planner doubles its grid at most this many times to make it move, then refuses.
STANDSTILL_REFINE_ROUNDS: int = 2

#: A cell is "stuck" (refined rather than backed off further) when its overshoot is
#: above this many CERTIFY_TOLERANCE and the last back-off did not halve it.
STUCK_ABOVE: float = 1e2

#: A commanded torque within this fraction of its limit counts as saturated (a run's
#: ``saturation_fraction``).
SATURATED_RELATIVE: float = 1e-9

#: A plan file agrees with what the robot, path and profile rebuilt from it give, to this
#: relative precision: its profile spans the path's interval and its joint table's rows
#: lie on the profile's cells, to this fraction of ``1 + |sf|``; the table's ``q, q', q'',
#: tau`` (export-c recomputes them rather than trusting them) to this fraction of each
#: quantity's largest magnitude in the table (at least 1).  The three example plans agree
#: to 0 (``s, q, q', q''``) and 1.5e-15 (``tau``: the planner's compiled projection against
#: Pinocchio's RNEA); edited waypoints, profile or inertias, or a spline rebuilt with other
#: options, differ by far more.
PLAN_FILE_TOLERANCE: float = 1e-9
