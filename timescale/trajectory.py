"""The nominal trajectory: a planned profile turned into functions of time.

:class:`NominalTrajectory` evaluates, at any ``t``, the path state
``s, s', s''`` and the joint motion ``q, q', q''`` with the nominal torque
``tau`` (eq. 2 through the projected dynamics); and at any ``s`` the velocity
profile ``s'_n(s)`` with its path acceleration ``s''_n(s)`` (what the on-line
scaler reads).  It saves to ``.npz`` (a dense table plus JSON metadata) and to
``.csv`` (one row every ``dt``), and loads from ``.npz``.

Time is read from a dense table ``(t_k, s_k, s'_k, s''_k)`` (4 rows per planner
cell): ``s(t)`` is the cubic Hermite through ``(s_k, s'_k)`` in ``t``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path as FilePath
from typing import Any

import numpy as np

from .errors import TimescaleError
from .profile import PathProfile, hermite
from .projection import ProjectedDynamics

#: Table rows per planner cell.
TABLE_PER_CELL = 4


@dataclass(frozen=True)
class TrajectorySample:
    """The trajectory at N times: ``t, s, sdot, sddot`` (N,); ``q, qd, qdd, tau`` (N, n)."""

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

    from . import __version__

    return {"timescale": __version__, "casadi": casadi.__version__,
            "pinocchio": pinocchio.__version__, "numpy": np.__version__}


class NominalTrajectory:
    """A minimum-time (or any) profile along a path, as functions of time and of ``s``.

    Args:
        dynamics: the projected dynamics the profile was planned on (gives ``q``
            and ``tau``); None for a trajectory loaded without its robot.
        profile: the planned profile (None when loaded from a table).
        table: ``(t, s, sdot, sddot)`` rows; built from ``profile`` when not given.
        metadata: JSON-serialisable facts (robot, path, limits, method, versions).
    """

    def __init__(self, dynamics: ProjectedDynamics | None, profile: PathProfile | None = None,
                 table: np.ndarray | None = None, metadata: dict[str, Any] | None = None) -> None:
        if profile is None and table is None:
            raise TimescaleError("a trajectory needs a profile or a table")
        self.dynamics, self.profile = dynamics, profile
        if table is None:
            t, s, sd = profile.time_table(TABLE_PER_CELL)
            table = np.column_stack([t, s, sd, profile.sddot(s)])
        self.table = np.asarray(table, dtype=float)
        self.metadata = dict(metadata or {})
        self._joint_table: np.ndarray | None = None

    @property
    def duration(self) -> float:
        """Traversal time (s)."""
        return float(self.table[-1, 0])

    # -- in s ----------------------------------------------------------------
    def velocity_profile(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``s'_n(s)`` (1/s) and ``s''_n(s)`` (1/s^2) at any ``s``."""
        s = np.asarray(s, dtype=float)
        if self.profile is not None:
            x, dx = self.profile.x(s)
            return np.sqrt(x), 0.5 * dx
        ts, tsd, tsdd = self.table[:, 1], self.table[:, 2], self.table[:, 3]
        return np.interp(s, ts, tsd), np.interp(s, ts, tsdd)

    # -- in t ----------------------------------------------------------------
    def path_state(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``s(t), s'(t), s''(t)`` at times ``t`` (clipped to ``[0, duration]``)."""
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.duration)
        T, S, SD, SDD = self.table.T
        k = np.clip(np.searchsorted(T, t, side="right") - 1, 0, T.size - 2)
        h = T[k + 1] - T[k]
        tau = np.where(h > 0, (t - T[k]) / np.where(h > 0, h, 1.0), 0.0)
        s, _ = hermite(S[k], S[k + 1], SD[k], SD[k + 1], np.where(h > 0, h, 1.0), tau)
        if self.profile is not None:
            s = np.clip(s, self.profile.s0, self.profile.sf)
            x, dx = self.profile.x(s)
            return s, np.sqrt(x), 0.5 * dx
        return s, np.interp(t, T, SD), np.interp(t, T, SDD)

    def sample(self, t: np.ndarray) -> TrajectorySample:
        """Everything at times ``t`` (N,), in one batched evaluation."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        s, sd, sdd = self.path_state(t)
        if self.dynamics is not None:
            p = self.dynamics.sample(s)
            qd = p.dq * sd[:, None]
            qdd = p.dq * sdd[:, None] + p.ddq * (sd**2)[:, None]
            return TrajectorySample(t, s, sd, sdd, p.q, qd, qdd, p.torque(sd, sdd))
        joint = self.metadata.get("joint_table")
        if joint is None:
            raise TimescaleError("this trajectory was loaded without its robot: only s(t), "
                                 "s'(t), s''(t) are available")
        cols = np.array(joint)
        n = (cols.shape[1] - 1) // 4
        vals = [np.column_stack([np.interp(s, cols[:, 0], cols[:, 1 + i * n + j])
                                 for j in range(n)]) for i in range(4)]
        return TrajectorySample(t, s, sd, sdd, *vals)

    # -- files ---------------------------------------------------------------------
    def save(self, file: str | FilePath, dt: float = 0.001) -> None:
        """Write ``.npz`` (table + metadata) or ``.csv`` (one row every ``dt`` seconds,
        header ``t,s,sdot,sddot,q1..qn,qd1..qdn,qdd1..qddn,tau1..taun``)."""
        file = FilePath(file)
        if file.suffix not in (".npz", ".csv"):
            raise TimescaleError(f"output file {str(file)!r}: expected a .npz or .csv name")
        if not (np.isfinite(dt) and dt > 0):
            raise TimescaleError(f"dt {dt!r}: expected a time step > 0 (s)")
        try:
            if file.suffix == ".npz":
                meta = dict(self.metadata)
                if self.dynamics is not None:
                    s = self.table[:, 1]
                    smp = self.sample(self.table[:, 0])
                    meta["joint_table"] = np.column_stack(
                        [s, smp.q, smp.qd, smp.qdd, smp.tau]).tolist()
                np.savez(file, table=self.table, metadata=json.dumps(meta))
            else:
                t = np.arange(0.0, self.duration, dt)
                t = np.append(t, self.duration) if t[-1] < self.duration else t
                smp = self.sample(t)
                n = smp.q.shape[1]
                header = ["t", "s", "sdot", "sddot"] + [f"{p}{i + 1}" for p in
                                                        ("q", "qd", "qdd", "tau")
                                                        for i in range(n)]
                data = np.column_stack([t, smp.s, smp.sdot, smp.sddot, smp.q, smp.qd,
                                        smp.qdd, smp.tau])
                np.savetxt(file, data, delimiter=",", header=",".join(header), comments="",
                           fmt="%.12g")
                meta = {k: v for k, v in self.metadata.items() if k != "joint_table"}
                with open(f"{file}.json", "w") as fh:  # the metadata beside the table
                    json.dump(meta, fh, indent=2)
        except OSError as exc:
            raise TimescaleError(f"cannot write {str(file)!r}: {exc.strerror}") from exc

    @classmethod
    def load(cls, file: str | FilePath,
             dynamics: ProjectedDynamics | None = None) -> NominalTrajectory:
        """Read a trajectory saved as ``.npz`` or ``.csv`` (with its ``.csv.json``
        metadata when present); pass ``dynamics`` to evaluate ``q`` and ``tau`` from the
        model instead of the stored table."""
        file = FilePath(file)
        if file.suffix == ".csv":
            return cls._load_csv(file, dynamics)
        try:
            with np.load(file) as data:
                table = data["table"]
                meta = json.loads(str(data["metadata"]))
        except (OSError, KeyError, ValueError) as exc:
            raise TimescaleError(f"{str(file)!r} is not a timescale trajectory file: "
                                 f"{exc}") from exc
        return cls(dynamics, None, table=table, metadata=meta)

    @classmethod
    def _load_csv(cls, file: FilePath, dynamics) -> NominalTrajectory:
        try:
            header = file.read_text().splitlines()[0].split(",")
            data = np.loadtxt(file, delimiter=",", skiprows=1, ndmin=2)
        except (OSError, ValueError, IndexError) as exc:
            raise TimescaleError(f"{str(file)!r} is not a timescale trajectory file: "
                                 f"{exc}") from exc
        if header[:4] != ["t", "s", "sdot", "sddot"] or (len(header) - 4) % 4:
            raise TimescaleError(f"{str(file)!r}: header {header[:5]}... is not "
                                 "t,s,sdot,sddot,q1..,qd1..,qdd1..,tau1..")
        meta_file = FilePath(f"{file}.json")
        meta = json.loads(meta_file.read_text()) if meta_file.is_file() else {}
        meta["joint_table"] = np.column_stack([data[:, 1], data[:, 4:]]).tolist()
        return cls(dynamics, None, table=data[:, :4], metadata=meta)
