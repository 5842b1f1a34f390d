"""Argument checks shared by the layers."""

from __future__ import annotations

from sphnet.errors import ConfigError


def check_positive_ints(owner: str, **values: object) -> None:
    """Raise ConfigError naming the first value that is not a positive int (a bool is not one here)."""
    for name, value in values.items():
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ConfigError(f"{owner}: {name} must be a positive int, got {value!r}")
