"""The nominal trajectory: a planned profile read as functions of time and of ``s``.

:class:`NominalTrajectory` reads one thing, the profile ``x(s) = s'^2``
(:class:`~timescale.planning.profile.PathProfile`), and derives everything from it:

    s(t)   the inverse of t(s) = integral ds / sqrt(x), solved to round-off
    s'     = sqrt(x(s)),   s'' = (1/2) dx/ds (the cubic's own derivative)
    q      = f(s),   q' = f'(s) s',   q'' = f'(s) s'' + f''(s) s'^2
    tau    = a1 s'' + a2 s'^2 + a3 s' + a4                          (eq. 2)

so ``q'`` and ``q''`` are the time derivatives of ``q(t)``.  It saves to ``.npz``
(the profile bit for bit, a joint table for use without the robot, JSON
metadata) and to ``.csv`` (one row every ``dt``, 17 significant digits, so the
rows can be differentiated), and loads from both.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..bounds import TRAJECTORY_CSV_MAX_ROWS
from ..errors import TimescaleError
from ..projection import ProjectedDynamics
from ..tolerances import PLAN_FILE_TOLERANCE
from .profile import PathProfile

#: Rows of the joint table stored in ``.npz`` files, per profile cell.
JOINT_TABLE_PER_CELL = 4

#: CSV number format: enough digits to round-trip a double.
CSV_FORMAT = "%.17g"


def csv_header_name(name: str) -> str:
    """A joint name as a CSV header cell: no comma, quote or line break."""
    return "".join("_" if c in ',"\r\n' else c for c in name)


@dataclass(frozen=True)
class TrajectorySample:
    """The trajectory at N points: ``t, s, sdot, sddot`` (N,); ``q, qd, qdd, tau`` (N, n)."""

    t: np.ndarray
    s: np.ndarray
    sdot: np.ndarray
    sddot: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray


def versions() -> dict[str, str]:
    """Versions of timescale and the libraries that shaped a result."""
    import casadi
    import pinocchio

    from .. import __version__

    return {"timescale": __version__, "casadi": casadi.__version__,
            "pinocchio": pinocchio.__version__, "numpy": np.__version__}


class NominalTrajectory:
    """A profile along a path, as functions of time and of ``s``.

    Args:
        dynamics: the projected dynamics the profile was planned on (gives ``q`` and
            ``tau``); None for a trajectory loaded without its robot.
        profile: the profile; None only for a trajectory loaded from a CSV table.
        metadata: JSON-serialisable facts (robot, path, limits, method, versions).
        joint_table: without ``dynamics``, rows ``s, q, qd, qdd, tau`` to interpolate.
        time_table: without ``profile``, rows ``t, s, sdot, sddot`` (a loaded CSV).
    """

    def __init__(self, dynamics: ProjectedDynamics | None, profile: PathProfile | None = None,
                 metadata: dict[str, Any] | None = None, joint_table: np.ndarray | None = None,
                 time_table: np.ndarray | None = None) -> None:
        if profile is None and time_table is None:
            raise TimescaleError("a trajectory needs a profile (or a loaded time table)")
        self.dynamics, self.profile = dynamics, profile
        self.metadata = dict(metadata or {})
        self.joint_table = None if joint_table is None else np.asarray(joint_table, float)
        self.time_table = None if time_table is None else np.asarray(time_table, float)

    @property
    def duration(self) -> float:
        """Traversal time (s)."""
        if self.profile is not None:
            return self.profile.traversal_time
        return float(self.time_table[-1, 0])

    # -- in s ----------------------------------------------------------------
    def velocity_profile(self, s: np.ndarray, side: str = "right"
                         ) -> tuple[np.ndarray, np.ndarray]:
        """``s'_n(s)`` (1/s) and ``s''_n(s)`` (1/s^2) at any ``s``."""
        s = np.asarray(s, dtype=float)
        if self.profile is not None:
            x, dx = self.profile.x(s, side)
            return np.sqrt(x), 0.5 * dx
        _, ts, tsd, tsdd = self.time_table.T
        return np.interp(s, ts, tsd), np.interp(s, ts, tsdd)

    def at_s(self, s: np.ndarray, side: str = "right", with_time: bool = True,
             with_torque: bool = True) -> TrajectorySample:
        """Everything at path parameters ``s`` (N,) (``t`` from the time law; NaN with
        ``with_time=False``, which saves its quadrature; ``tau`` NaN with
        ``with_torque=False``, which saves the projection - for a check that computes the
        torques its own way).

        ``side`` picks the one-sided ``s''`` at a node where it jumps.
        """
        s = np.atleast_1d(np.asarray(s, dtype=float))
        sd, sdd = self.velocity_profile(s, side)
        if not with_time:
            t = np.full(s.size, np.nan)
        elif self.profile is not None:
            t = self.profile.time_at(s)
        else:
            t = np.interp(s, self.time_table[:, 1], self.time_table[:, 0])
        return self._joints(t, s, sd, sdd, with_torque)

    # -- in t ----------------------------------------------------------------
    def path_state(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``s(t), s'(t), s''(t)`` at times ``t`` (clipped to ``[0, duration]``)."""
        t = np.asarray(t, dtype=float)
        if self.profile is not None:
            return self.profile.state_at_time(t)
        T, S, SD, SDD = self.time_table.T
        t = np.clip(t, 0.0, self.duration)
        return np.interp(t, T, S), np.interp(t, T, SD), np.interp(t, T, SDD)

    def sample(self, t: np.ndarray) -> TrajectorySample:
        """Everything at times ``t`` (N,), in one batched evaluation."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        s, sd, sdd = self.path_state(t)
        return self._joints(t, s, sd, sdd)

    def _joints(self, t, s, sd, sdd, with_torque: bool = True) -> TrajectorySample:
        if self.dynamics is not None:
            if with_torque:
                p = self.dynamics.sample(s)
                q, dq, ddq = p.q, p.dq, p.ddq
            else:  # the path alone: no projection
                q, dq, ddq = (np.reshape(v, (s.size, -1)) for v in self.dynamics.path(s))
            qd = dq * sd[:, None]
            qdd = dq * sdd[:, None] + ddq * (sd**2)[:, None]
            tau = p.torque(sd, sdd) if with_torque else np.full(q.shape, np.nan)
            return TrajectorySample(t, s, sd, sdd, q, qd, qdd, tau)
        if self.joint_table is None:
            raise TimescaleError("this trajectory was loaded without its robot: only s(t), "
                                 "s'(t), s''(t) are available")
        cols = self.joint_table
        n = (cols.shape[1] - 1) // 4
        vals = [np.column_stack([np.interp(s, cols[:, 0], cols[:, 1 + i * n + j])
                                 for j in range(n)]) for i in range(4)]
        return TrajectorySample(t, s, sd, sdd, *vals)

    def arrival_speed(self) -> float:
        """The largest joint speed at the path's end (rad/s or m/s; 0 for a plan that
        arrives at rest): from the robot, or from the joint table of a loaded plan."""
        end = self.profile.sf if self.profile is not None else self.time_table[-1, 1]
        return float(np.abs(self.at_s(np.array([end]), with_time=False,
                                      with_torque=False).qd).max())

    # -- files ---------------------------------------------------------------------
    def joint_names(self) -> list[str]:
        """The joints' names: the robot's, else the loaded metadata's ``joints``, else
        ``1..n`` (a table saved without them)."""
        if self.dynamics is not None:
            return list(self.dynamics.robot.joint_names)
        if isinstance(self.metadata.get("joints"), list):
            return [str(j) for j in self.metadata["joints"]]
        n = None if self.joint_table is None else (self.joint_table.shape[1] - 1) // 4
        return [str(i + 1) for i in range(n or 0)]

    def save(self, file: str | Path, dt: float = 0.001) -> list[Path]:
        """Write ``.npz`` (profile + joint table + metadata) or ``.csv`` (one row every
        ``dt`` seconds, header ``t,s,sdot,sddot,q[j]..,qd[j]..,qdd[j]..,tau[j]..`` for the
        joints ``j`` by name, and the metadata beside it in ``FILE.csv.json``); the
        metadata holds the joints' names and units (``joints``, ``joint_units``).
        Returns the files written."""
        file = Path(file)
        if file.suffix not in (".npz", ".csv"):
            raise TimescaleError(f"output file {str(file)!r}: expected a .npz or .csv name")
        if not (np.isfinite(dt) and dt > 0):
            raise TimescaleError(f"dt {dt!r}: expected a time step > 0 (s)")
        rows = self.duration / dt
        if file.suffix == ".csv" and rows > TRAJECTORY_CSV_MAX_ROWS:
            raise TimescaleError(f"dt {dt:g} s: the trajectory's {self.duration:.4g} s make "
                                 f"{rows:.3g} rows of {str(file)!r}, more than "
                                 f"{TRAJECTORY_CSV_MAX_ROWS} (timescale.bounds."
                                 "TRAJECTORY_CSV_MAX_ROWS)",
                                 hint="a longer --dt, or a .npz file (the profile itself)")
        if self.profile is None:
            raise TimescaleError("a trajectory loaded from a CSV table cannot be saved again")
        meta = dict(self.metadata)
        if self.dynamics is not None:
            meta["joints"] = self.joint_names()
            meta["joint_units"] = list(self.dynamics.robot.joint_units)
        try:
            if file.suffix == ".npz":
                arrays = self.profile.arrays()
                if self.dynamics is not None:
                    s = table_points(self.profile)
                    smp = self.at_s(s)
                    arrays["joint_table"] = np.column_stack([s, smp.q, smp.qd, smp.qdd, smp.tau])
                elif self.joint_table is not None:
                    arrays["joint_table"] = self.joint_table
                np.savez(file, metadata=json.dumps(meta), **arrays)
                return [file]
            else:
                t = np.arange(0.0, self.duration, dt)
                t = np.append(t, self.duration) if t[-1] < self.duration else t
                smp = self.sample(t)
                names = [csv_header_name(j) for j in self.joint_names()]
                header = ["t", "s", "sdot", "sddot"] + [f"{p}[{j}]" for p in
                                                        ("q", "qd", "qdd", "tau")
                                                        for j in names]
                data = np.column_stack([t, smp.s, smp.sdot, smp.sddot, smp.q, smp.qd,
                                        smp.qdd, smp.tau])
                np.savetxt(file, data, delimiter=",", header=",".join(header), comments="",
                           fmt=CSV_FORMAT)
                with open(f"{file}.json", "w") as fh:  # the metadata beside the table
                    json.dump(meta, fh, indent=2)
                return [file, Path(f"{file}.json")]
        except OSError as exc:
            raise TimescaleError(f"cannot write {str(file)!r}: {exc.strerror}") from exc

    @classmethod
    def load(cls, file: str | Path,
             dynamics: ProjectedDynamics | None = None) -> NominalTrajectory:
        """Read a trajectory saved as ``.npz`` (its profile exactly) or ``.csv`` (its time
        table; metadata from ``FILE.csv.json`` when present).  Pass ``dynamics`` to
        evaluate ``q`` and ``tau`` from the model instead of the stored table."""
        file = Path(file)
        if file.suffix == ".csv":
            return cls._load_csv(file, dynamics)
        data = read_npz(file)
        try:
            profile = PathProfile.from_arrays(data)
            meta = _metadata(data)
            joint = _joint_table(data, profile)
        except TimescaleError as exc:
            raise TimescaleError(f"{str(file)!r}: {exc}", hint=PLAN_FILE_HINT) from None
        return cls(dynamics, profile, metadata=meta, joint_table=joint)

    @classmethod
    def _load_csv(cls, file: Path, dynamics) -> NominalTrajectory:
        try:
            header = file.read_text().splitlines()[0].split(",")
            data = np.loadtxt(file, delimiter=",", skiprows=1, ndmin=2)
        except (OSError, ValueError, IndexError) as exc:
            raise TimescaleError(f"{str(file)!r} is not a timescale trajectory file: "
                                 f"{exc}") from exc
        if header[:4] != ["t", "s", "sdot", "sddot"] or (len(header) - 4) % 4:
            raise TimescaleError(f"{str(file)!r}: header {header[:5]}... is not "
                                 "t,s,sdot,sddot,q[j]..,qd[j]..,qdd[j]..,tau[j]..")
        meta_file = Path(f"{file}.json")
        meta = json.loads(meta_file.read_text()) if meta_file.is_file() else {}
        return cls(dynamics, None, metadata=meta,
                   joint_table=np.column_stack([data[:, 1], data[:, 4:]]),
                   time_table=data[:, :4])


#: What to do about a plan file that is refused.
PLAN_FILE_HINT = ("a plan file is what 'timescale plan ... --out FILE.npz' wrote, read as it "
                  "is: plan it again rather than edit it")

#: ``.npy`` header readers by format version (numpy writes 1.0, and 2.0 for big headers).
_NPY_HEADERS = {(1, 0): np.lib.format.read_array_header_1_0,
                (2, 0): np.lib.format.read_array_header_2_0}


def read_npz(file: Path) -> dict[str, np.ndarray]:
    """The arrays of the ``.npz`` file ``file``, after its size on disk and every array's
    declared size (its ``.npy`` header) have been checked against
    :data:`~timescale.bounds.PLAN_FILE_MAX_BYTES`: no array is read before.  Anything
    unreadable (missing, empty, truncated, not a zip of ``.npy`` arrays, a pickled object)
    is a :class:`TimescaleError` naming the file."""
    import zipfile
    import zlib

    from ..bounds import PLAN_FILE_MAX_BYTES

    name = repr(str(file))
    try:
        size = file.stat().st_size
    except OSError as exc:
        raise TimescaleError(f"cannot read {name}: {exc.strerror}",
                             hint="give the .npz file 'timescale plan --out' wrote") from None
    if size > PLAN_FILE_MAX_BYTES:
        raise TimescaleError(f"{name} is {size / 2**20:.1f} MB: expected a plan file of at "
                             f"most {PLAN_FILE_MAX_BYTES / 2**20:.0f} MB "
                             "(timescale.bounds.PLAN_FILE_MAX_BYTES)", hint=PLAN_FILE_HINT)
    try:
        with zipfile.ZipFile(file) as archive:
            declared, members = 0, {}
            for info in archive.infolist():
                if not info.filename.endswith(".npy"):
                    raise TimescaleError(f"{name} holds {info.filename!r}: expected only "
                                         ".npy arrays")
                with archive.open(info) as fh:
                    version = np.lib.format.read_magic(fh)
                    if version not in _NPY_HEADERS:
                        raise TimescaleError(f"{name}: {info.filename!r} is .npy format "
                                             f"{version}: expected 1.0 or 2.0")
                    shape, _, dtype = _NPY_HEADERS[version](fh)
                declared += int(np.prod(shape, dtype=object)) * dtype.itemsize
                if declared > PLAN_FILE_MAX_BYTES:
                    raise TimescaleError(f"{name}: its arrays declare more than "
                                         f"{PLAN_FILE_MAX_BYTES / 2**20:.0f} MB (up to "
                                         f"{info.filename!r}, shape {shape}): expected at most "
                                         "timescale.bounds.PLAN_FILE_MAX_BYTES")
                members[info.filename[:-4]] = info
            with np.load(file, allow_pickle=False) as data:
                return {key: np.array(data[key]) for key in members}
    except TimescaleError as exc:
        exc.hint = exc.hint or PLAN_FILE_HINT
        raise
    except (OSError, EOFError, ValueError, KeyError, TypeError, zipfile.BadZipFile,
            zlib.error, NotImplementedError) as exc:
        what = "empty" if size == 0 else f"{type(exc).__name__}: {exc}"
        raise TimescaleError(f"{name} is not a timescale trajectory file (a .npz of numpy "
                             f"arrays): {what}", hint=PLAN_FILE_HINT) from None


def _metadata(data: dict[str, np.ndarray]) -> dict[str, Any]:
    """The plan's ``metadata`` array: one JSON object (robot, path, limits, ...)."""
    raw = data.get("metadata")
    if raw is None or raw.dtype.kind != "U" or raw.shape != ():
        what = "no metadata" if raw is None else f"metadata of {raw.dtype}, shape {raw.shape}"
        raise TimescaleError(f"{what}: expected one JSON text (robot, path, limits, ...)")
    try:
        meta = json.loads(str(raw))
    except (ValueError, RecursionError) as exc:
        raise TimescaleError(f"metadata is not JSON ({exc})") from None
    if not isinstance(meta, dict):
        raise TimescaleError(f"metadata is a JSON {type(meta).__name__}: expected an object "
                             "(robot, path, limits, ...)")
    return meta


def _joint_table(data: dict[str, np.ndarray], profile: PathProfile) -> np.ndarray | None:
    """The plan's ``joint_table`` (None if it has none): rows ``s, q, qd, qdd, tau`` of
    ``1 + 4 n`` finite numbers, ``s`` non-decreasing within the profile's interval."""
    table = data.get("joint_table")
    if table is None:
        return None
    if table.dtype.kind not in "fiu" or table.ndim != 2 or table.shape[0] < 2 or (
            table.shape[1] < 5 or (table.shape[1] - 1) % 4):
        raise TimescaleError(f"joint_table is a {table.ndim}-D array of {table.dtype}, shape "
                             f"{table.shape}: expected rows s, q, qd, qdd, tau (at least 2 "
                             "rows of 1 + 4 n numbers)")
    table = table.astype(float)
    bad = np.argwhere(~np.isfinite(table))
    if bad.size:
        raise TimescaleError(f"joint_table[{bad[0][0]}, {bad[0][1]}] = "
                             f"{float(table[tuple(bad[0])])!r}: expected finite numbers")
    rows = JOINT_TABLE_PER_CELL * profile.cells + 1
    if table.shape[0] != rows:
        raise TimescaleError(f"joint_table has {table.shape[0]} rows: expected {rows}, "
                             f"{JOINT_TABLE_PER_CELL} per cell of the profile and its end")
    gap = np.abs(table[:, 0] - table_points(profile)).max()
    if gap > PLAN_FILE_TOLERANCE * (1.0 + abs(profile.sf)):
        raise TimescaleError(f"joint_table's s is {gap:.3g} away from the profile's cells "
                             f"(it runs from {float(table[0, 0])!r} to {float(table[-1, 0])!r}, "
                             f"the profile from {profile.s0!r} to {profile.sf!r}): expected "
                             f"{JOINT_TABLE_PER_CELL} rows evenly in each cell")
    return table


def table_points(profile: PathProfile) -> np.ndarray:
    """The ``s`` of a joint table's rows (``4 M + 1``,): :data:`JOINT_TABLE_PER_CELL` evenly
    in each of the profile's cells, then its end ``sf``."""
    tau = np.linspace(0.0, 1.0, JOINT_TABLE_PER_CELL + 1)[:-1]
    return np.append((profile.s[:-1, None] + tau * profile.h[:, None]).ravel(), profile.sf)
