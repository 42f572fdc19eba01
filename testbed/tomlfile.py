"""Reading a user's TOML file (vehicle, scenario, sweep) with errors that name it."""

from __future__ import annotations

import tomllib
from pathlib import Path

from testbed.errors import TestbedError


def read_toml(path: str | Path, what: str) -> tuple[dict, str]:
    """Parse ``path``; returns ``(data, text)``. An unreadable file or malformed TOML is a
    TestbedError naming the file (``what`` is the kind of file and the error's field)."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise TestbedError(f"cannot read {what} file {path}: {exc.strerror}", what) from exc
    return parse_toml(text, str(path), what), text


def parse_toml(text: str, source: str, what: str) -> dict:
    """Parse TOML text read from ``source``; malformed TOML is a TestbedError naming it."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise TestbedError(f"{source}: not valid TOML: {exc}", what) from exc
