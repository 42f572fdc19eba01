"""Shipped scenario files (TOML), one per experiment of the paper.

    shipped_names()                 # ["bump_60loss_cor1", ...], sorted
    shipped_path("bump_60loss_cor1")  # Path of the file, or None
    shipped_sweep("controller_x_fault_x_delay")   # a sweep file in scenarios/sweeps/, or None

``testbed run NAME`` accepts a shipped name wherever it accepts a file, and ``testbed sweep
NAME`` a shipped sweep's; the formats are :mod:`testbed.scenario` and :mod:`testbed.sweep`
(reference: docs/scenarios.md).
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path


def _folder() -> Path:
    return Path(str(resources.files("scenarios")))


def shipped_names() -> list[str]:
    """Names (file stems) of every shipped scenario."""
    return sorted(p.stem for p in _folder().glob("*.toml"))


def shipped_path(name: str) -> Path | None:
    """The shipped scenario file called ``name`` (with or without ``.toml``), or None."""
    stem = name[:-5] if name.endswith(".toml") else name
    path = _folder() / f"{stem}.toml"
    return path if path.is_file() else None


def shipped_sweeps() -> list[str]:
    """Names of the shipped sweep files (``scenarios/sweeps/*.toml``)."""
    return sorted(p.stem for p in (_folder() / "sweeps").glob("*.toml"))


def shipped_sweep(name: str) -> Path | None:
    """The shipped sweep file called ``name`` (with or without ``.toml``), or None."""
    stem = name[:-5] if name.endswith(".toml") else name
    path = _folder() / "sweeps" / f"{stem}.toml"
    return path if path.is_file() else None
