"""Where the data files of ``models/`` (robots, paths, scenarios) are found.

Installed, they are the package ``timescale.models``; in a source checkout that
is not installed, the ``models/`` folder beside the package.
"""

from __future__ import annotations

import sys
from importlib import resources
from pathlib import Path
from typing import Any

from .errors import TimescaleError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib


def models_dir() -> Path:
    """The folder holding ``robots/``, ``paths/`` and the scenario files."""
    try:
        root = resources.files("timescale.models")
        path = Path(str(root))
        if path.is_dir():
            return path
    except ModuleNotFoundError:
        pass
    return Path(__file__).resolve().parent.parent / "models"


def read_toml(path: Path) -> dict[str, Any]:
    """Parse a TOML file, turning a syntax error into a :class:`TimescaleError`."""
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError as exc:
        raise TimescaleError(f"file {str(path)!r} does not exist") from exc
    except tomllib.TOMLDecodeError as exc:
        raise TimescaleError(f"file {str(path)!r} is not valid TOML: {exc}") from exc
