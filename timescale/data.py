"""Where the data files of ``models/`` (robots, paths, scenarios) are found, and how a
file a user gives is read: :func:`read_text` (bounded, UTF-8) and :func:`read_toml`.

Installed, the data files are the package ``timescale.models``; in a source checkout
that is not installed, the ``models/`` folder beside the package.
"""

from __future__ import annotations

import sys
from importlib import resources
from pathlib import Path
from typing import Any

from .bounds import INPUT_FILE_MAX_BYTES, TOML_MAX_NESTING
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


def read_text(path: Path, what: str = "file") -> str:
    """The text of a file a user gave (a waypoint CSV, a scenario, a sweep spec, a URDF),
    checked before anything parses it: at most :data:`~timescale.bounds.INPUT_FILE_MAX_BYTES`
    bytes, UTF-8 (an optional byte-order mark is dropped), no NUL byte.

    Args:
        path: the file.
        what: what it is, for the message (``"waypoint file"``, ...).

    Raises:
        TimescaleError: a missing or unreadable file, one too large, text that is not
            UTF-8 (UTF-16 named as such) or holds a NUL byte (a binary file).
    """
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            data = fh.read(INPUT_FILE_MAX_BYTES + 1)
    except FileNotFoundError as exc:
        raise TimescaleError(f"{what} {str(path)!r} does not exist") from exc
    except OSError as exc:
        raise TimescaleError(f"{what} {str(path)!r} cannot be read: {exc.strerror}") from exc
    if len(data) > INPUT_FILE_MAX_BYTES:
        raise TimescaleError(
            f"{what} {str(path)!r} is larger than {INPUT_FILE_MAX_BYTES} bytes "
            "(timescale.bounds.INPUT_FILE_MAX_BYTES)", hint="is it the file you meant?")
    save_as = "save it as UTF-8 text (no byte-order mark needed)"
    if data[:2] in (b"\xff\xfe", b"\xfe\xff"):
        raise TimescaleError(f"{what} {str(path)!r} is UTF-16 text, not UTF-8", hint=save_as)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise TimescaleError(
            f"{what} {str(path)!r} is not UTF-8 text: byte 0x{data[exc.start]:02x} at offset "
            f"{exc.start} is not valid UTF-8", hint=save_as) from None
    if "\0" in text:
        raise TimescaleError(f"{what} {str(path)!r} holds a NUL byte at offset "
                             f"{text.index(chr(0))}: a binary file, expected UTF-8 text",
                             hint=save_as)
    return text.removeprefix("\ufeff")


def _deeper_than(value: Any, limit: int) -> bool:
    """Whether parsed TOML nests tables and arrays deeper than ``limit`` levels (a scalar
    is 0, a table or array 1 + its deepest member); iterative, so that a file of dotted
    keys 10^5 deep (which the parser builds without recursing) is no RecursionError."""
    stack = [(value, 0)]
    while stack:
        item, depth = stack.pop()
        if isinstance(item, (dict, list)):
            if depth + 1 > limit:
                return True
            stack.extend((v, depth + 1) for v in (item.values() if isinstance(item, dict)
                                                    else item))
    return False


def read_toml(path: Path, what: str = "file") -> dict[str, Any]:
    """Parse a TOML file (read by :func:`read_text`), turning a syntax error, text that
    is not UTF-8 and nesting deeper than :data:`~timescale.bounds.TOML_MAX_NESTING` into a
    :class:`TimescaleError`."""
    text = read_text(path, what)
    deep = (f"{what} {str(path)!r} nests tables and arrays deeper than {TOML_MAX_NESTING} "
            "levels (timescale.bounds.TOML_MAX_NESTING)")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise TimescaleError(f"{what} {str(path)!r} is not valid TOML: {exc}") from exc
    except RecursionError:  # the parser recurses once per level: far beyond the bound
        raise TimescaleError(deep) from None
    if _deeper_than(data, TOML_MAX_NESTING):
        raise TimescaleError(deep)
    return data
