"""URDF arms through Pinocchio: locating example-robot-data files, loading, locking joints.

Pinocchio parses the URDF (tree, placements, inertias, limits, damping); the
dynamics are then built symbolically by :mod:`timescale.robot.rigid_body`.  Pinocchio
accepts URDFs with zero effort limits, negative masses or massless chains
silently; :class:`timescale.robot.model.Robot` checks those itself.
"""

from __future__ import annotations

import contextlib
import importlib.metadata as metadata
import os
import sys
import tempfile
from collections.abc import Mapping, Sequence
from functools import lru_cache
from pathlib import Path
from typing import Any
from xml.etree import ElementTree

import numpy as np
import pinocchio as pin

from ..bounds import URDF_NUMBER_MAX
from ..data import read_text
from ..errors import RobotModelError, TimescaleError
from .model import JointLimits, Robot, per_joint

#: Arms of example-robot-data known to timescale: name -> (URDF path below the
#: package's ``robots/`` folder, joints locked by default with their values).
EXAMPLE_ROBOTS: dict[str, tuple[str, dict[str, float]]] = {
    "ur3": ("ur_description/urdf/ur3_robot.urdf", {}),
    "ur5": ("ur_description/urdf/ur5_robot.urdf", {}),
    "ur10": ("ur_description/urdf/ur10_robot.urdf", {}),
    "panda": (
        "panda_description/urdf/panda.urdf",
        {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0},
    ),
    "kinova": ("kinova_description/robots/kinova.urdf", {}),
    "talos_arm": ("talos_data/robots/talos_left_arm.urdf", {}),
    "xarm7": ("xarm_description/urdf/xarm7.urdf", {}),
    "z1": ("z1_description/urdf/z1.urdf", {}),
}


@lru_cache(maxsize=1)
def _example_robot_data_files() -> dict[str, Path]:
    """URDF files of the installed example-robot-data, keyed by the path below ``robots/``.

    Works for the data-only 6.x wheel and for 5.x (installed with
    example-robot-data-loaders): both are found through their file lists.
    """
    try:
        dist = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError as exc:
        raise RobotModelError(
            "package example-robot-data is not installed: pip install example-robot-data"
        ) from exc
    out = {}
    for f in dist.files or []:
        s = str(f).replace("\\", "/")
        if s.endswith(".urdf") and "/robots/" in s:
            out[s.split("/robots/", 1)[1]] = Path(dist.locate_file(f))
    return out


def example_robot_urdf(name: str) -> Path:
    """Path of the URDF file of an example-robot-data arm, by timescale name."""
    rel = EXAMPLE_ROBOTS[name][0]
    files = _example_robot_data_files()
    if rel not in files:
        raise RobotModelError(
            f"robot {name!r}: {rel} is not in the installed example-robot-data package")
    return files[rel]


@contextlib.contextmanager
def _stderr_captured():
    """Capture what C++ code writes to file descriptor 2 (urdfdom's parse errors), so
    that a failure is one line naming the reason rather than the parser's lines before
    timescale's; yields a function returning the captured text."""
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        os.dup2(tmp.fileno(), 2)
        text: list[str] = []
        try:
            yield lambda: "".join(text)
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            text.append(tmp.read().decode(errors="replace"))


def load_urdf(
    path: str | Path,
    *,
    name: str | None = None,
    locked: Mapping[str, float] | None = None,
    torque_limits: float | Sequence[float] | Mapping[str, float] | None = None,
    velocity_limits: float | Sequence[float] | Mapping[str, float] | None = None,
    damping: float | Sequence[float] | Mapping[str, float] | None = None,
    gravity: Sequence[float] | None = None,
) -> Robot:
    """Load a URDF arm.

    Args:
        path: URDF file.
        name: robot name (default: the file's stem).
        locked: joints to lock, name -> position (rad or m); they leave the model.
        torque_limits: override the URDF ``effort`` limits (N m or N): one value,
            n values, or a mapping joint -> value.  A zero or missing effort limit
            is an error unless given here.
        velocity_limits: override the URDF velocity limits (rad/s or m/s); a zero
            or missing URDF limit means "no limit" (inf).
        damping: override the URDF ``<dynamics damping>`` (viscous friction).
        gravity: gravity vector (3,), m/s^2; default Pinocchio's (0, 0, -9.81).
    """
    path = Path(path)
    name = name or path.stem
    if not path.is_file():
        raise RobotModelError(f"URDF file {str(path)!r} does not exist")
    try:
        text = read_text(path, "URDF file")
    except TimescaleError as exc:  # too large, not UTF-8, binary
        raise RobotModelError(str(exc), hint=exc.hint or None) from None
    model = _parse(text, path)
    mimics, zero_velocity = _mimic_joints(text, path)
    model = _lock(model, dict(locked or {}), name)
    _check_parsed(model, mimics, path)
    if gravity is not None:
        model.gravity = pin.Motion(np.asarray(gravity, dtype=float), np.zeros(3))
    names = [model.names[i] for i in range(1, model.njoints)]
    urdf_effort = np.array(model.effortLimit, dtype=float)
    urdf_velocity = np.array(model.velocityLimit, dtype=float)
    velocity = np.where(urdf_velocity > 0, urdf_velocity, np.inf)
    lower, upper = _position_limits(model)
    limits = JointLimits(lower, upper, velocity, urdf_effort)
    if torque_limits is not None:
        limits = JointLimits(lower, upper, velocity,
                             per_joint(torque_limits, names, "torque limit", name, urdf_effort))
    moving = [j for j in zero_velocity if j in names]
    if moving and velocity_limits is None:
        import warnings

        warnings.warn(f"URDF file {str(path)!r}: joint{'s' if len(moving) > 1 else ''} "
                      f"{', '.join(map(repr, moving))} declare velocity=\"0\", read as no "
                      "velocity limit (as Pinocchio and urdfdom do): pass velocity_limits "
                      "to give one", stacklevel=2)
    if velocity_limits is not None:
        limits = JointLimits(lower, upper,
                             per_joint(velocity_limits, names, "velocity limit", name, velocity),
                             limits.torque)
    damp = np.array(model.damping, dtype=float)
    if damping is not None:
        damp = per_joint(damping, names, "damping", name, damp)
    bad = [f"{n} ({t:g})" for n, t in zip(names, limits.torque) if not t > 0]
    if bad:
        raise RobotModelError(
            f"robot {name!r}: URDF {path.name} has no positive effort limit for joint(s) "
            f"{', '.join(bad)}; pass torque_limits=... to set them")
    return Robot(name, model, limits, damp, description=f"URDF {path.name}", source=str(path))


def _parse(text: str, path: Path) -> pin.Model:
    """Pinocchio's model of a URDF text.  urdfdom reports some errors only as lines on
    stderr and goes on (an inertia element that is not a number leaves the link with
    zero inertia): any line of its starting with ``Error`` refuses the file."""
    try:
        with _stderr_captured() as said:   # urdfdom writes its own lines to stderr
            model = pin.buildModelFromXML(text)
    except Exception as exc:  # Pinocchio raises plain exceptions on parse errors
        reasons = [ln.strip() for ln in (said() + "\n" + str(exc)).splitlines() if ln.strip()]
        first = reasons[0] if reasons else type(exc).__name__
        raise RobotModelError(f"URDF file {str(path)!r} could not be parsed: {first}") from exc
    errors = [ln.strip() for ln in said().splitlines() if ln.strip().startswith("Error")]
    if errors:
        raise RobotModelError(f"URDF file {str(path)!r} could not be parsed: "
                              f"{' '.join(errors[0].split())}")
    if said().strip():                 # (warnings of a file that parsed: pass them on)
        sys.stderr.write(said())
    if model.nv == 0:
        raise RobotModelError(f"URDF file {str(path)!r} has no movable joints")
    return model


def _mimic_joints(text: str, path: Path) -> tuple[dict[str, str], list[str]]:
    """Moving joints of a URDF that mimic another: name -> the joint they follow; and the
    moving joints whose ``<limit>`` declares ``velocity="0"``.  A moving joint's ``<axis
    xyz>`` must not be zero (Pinocchio takes it, and its direction is then 0/0)."""
    try:
        root = ElementTree.fromstring(text)
    except ElementTree.ParseError as exc:
        raise RobotModelError(f"URDF file {str(path)!r} is not well-formed XML: {exc}") from None
    out, zero_velocity = {}, []
    for joint in root.findall("joint"):
        if joint.get("type") in ("fixed", "floating", "planar", None):
            continue
        mimic, axis, limit = joint.find("mimic"), joint.find("axis"), joint.find("limit")
        try:
            if limit is not None and float(limit.get("velocity", "nan")) == 0:
                zero_velocity.append(joint.get("name", ""))
        except ValueError:  # urdfdom has refused it already
            pass
        if mimic is not None:
            out[joint.get("name", "")] = mimic.get("joint", "?")
        xyz = (axis.get("xyz", "1 0 0") if axis is not None else "1 0 0").split()
        try:
            zero = not any(float(v) for v in xyz)
        except ValueError:  # urdfdom has refused it already
            zero = False
        if zero:
            raise RobotModelError(f"URDF file {str(path)!r}: joint {joint.get('name')!r} has "
                                  f"axis xyz = {' '.join(xyz)!r}: expected a nonzero vector")
    return out, zero_velocity


def _check_parsed(model: pin.Model, mimics: dict[str, str], path: Path) -> None:
    """Refuse what Pinocchio parses but timescale would plan wrongly: a moving joint that
    mimics another (timescale's joints are independent), position limits with
    ``lower > upper``, and inertias or placements that are not finite numbers of at most
    :data:`~timescale.bounds.URDF_NUMBER_MAX`."""
    where = f"URDF file {str(path)!r}"
    for i in range(1, model.njoints):
        joint = model.names[i]
        if joint in mimics:
            raise RobotModelError(
                f"{where}: joint {joint!r} mimics joint {mimics[joint]!r}; timescale plans "
                "independent joints only",
                hint=f"lock it (locked={{{joint!r}: value}}) or remove its <mimic> element")
        jm = model.joints[i]
        if jm.nq == 1:
            lo, hi = model.lowerPositionLimit[jm.idx_q], model.upperPositionLimit[jm.idx_q]
            if lo > hi:
                raise RobotModelError(f"{where}: joint {joint!r} has lower limit {lo:g} above "
                                      f"its upper limit {hi:g}: expected lower <= upper")
        inertia, placement = model.inertias[i], model.jointPlacements[i]
        lever = inertia.lever if inertia.mass > 0 else []  # (a mass <= 0: Robot refuses it)
        numbers = np.concatenate([[inertia.mass], lever, inertia.inertia.ravel(),
                                  placement.translation, placement.rotation.ravel()])
        if not (np.all(np.isfinite(numbers)) and np.abs(numbers).max() <= URDF_NUMBER_MAX):
            raise RobotModelError(f"{where}: joint {joint!r} or its link has a mass, inertia "
                                  f"or origin that is not a finite number of at most "
                                  f"{URDF_NUMBER_MAX:g} (timescale.bounds.URDF_NUMBER_MAX)")


def _lock(model: pin.Model, locked: dict[str, float], robot: str) -> pin.Model:
    if not locked:
        return model
    ids, q_ref = [], pin.neutral(model)
    for joint, value in locked.items():
        if not model.existJointName(joint):
            raise RobotModelError(
                f"robot {robot!r}: cannot lock unknown joint {joint!r} "
                f"(joints: {', '.join(model.names[1:])})")
        jid = model.getJointId(joint)
        jm = model.joints[jid]
        if jm.nq != 1:
            raise RobotModelError(f"robot {robot!r}: joint {joint!r} ({jm.shortname()}) "
                                  "cannot be locked at one value")
        q_ref[jm.idx_q] = float(value)
        ids.append(jid)
    return pin.buildReducedModel(model, ids, q_ref)


def _position_limits(model: pin.Model) -> tuple[np.ndarray, np.ndarray]:
    lower, upper = [], []
    for i in range(1, model.njoints):
        jm = model.joints[i]
        if jm.nq == 2:  # continuous joint stored as (cos, sin): no position limit
            lower.append(-np.inf)
            upper.append(np.inf)
            continue
        lo, hi = model.lowerPositionLimit[jm.idx_q], model.upperPositionLimit[jm.idx_q]
        if not lo < hi:  # URDF without limits gives lo == hi (lo > hi: _check_parsed)
            lo, hi = -np.inf, np.inf
        lower.append(lo)
        upper.append(hi)
    return np.array(lower), np.array(upper)


def describe_example_robots() -> list[dict[str, Any]]:
    """Name, DOF and torque limits of each example-robot-data arm (for ``timescale robots``)."""
    rows = []
    for name in EXAMPLE_ROBOTS:
        try:
            robot = load_example_robot(name)
        except RobotModelError as exc:
            rows.append({"name": name, "dof": None, "torque_limits": None, "error": str(exc)})
            continue
        rows.append({"name": name, "dof": robot.n, "torque_limits": robot.torque_limits.tolist()})
    return rows


def load_example_robot(name: str, **options: Any) -> Robot:
    """Load an example-robot-data arm by timescale name (see :data:`EXAMPLE_ROBOTS`)."""
    options.setdefault("locked", EXAMPLE_ROBOTS[name][1])
    return load_urdf(example_robot_urdf(name), name=name, **options)
