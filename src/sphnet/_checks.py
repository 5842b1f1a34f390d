"""Checks at public boundaries, one exception per kind of mistake (a bool is not an int here).

- a setting or argument value out of range (a bandwidth, a count, a probability): :class:`ConfigError`;
- an array of the wrong type, shape or dtype: :class:`InputArrayError`.
"""

from __future__ import annotations

import numbers

import numpy as np
import torch

from sphnet.errors import ConfigError, InputArrayError

__all__ = [
    "as_int",
    "as_tensor",
    "check_ints_at_least",
    "check_positive_ints",
    "check_probability",
]


def as_int(value: object) -> int | None:
    """``value`` as a Python int when it is an integer: an int, a numpy integer or a one-element integer
    tensor (a size under ``torch.jit.trace``); never a bool. None for anything else."""
    if isinstance(value, torch.Tensor):
        whole = value.numel() == 1 and not (value.is_floating_point() or value.is_complex())
        return int(value) if whole and value.dtype != torch.bool else None
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Integral):
        return None
    return int(value)


def check_ints_at_least(owner: str, minimum: int, **values: object) -> None:
    """Raise ConfigError naming the first value that is not an int >= ``minimum``."""
    for name, value in values.items():
        if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
            expected = "a positive int" if minimum == 1 else f"an int >= {minimum}"
            raise ConfigError(f"{owner}: {name} must be {expected}, got {value!r}")


def check_positive_ints(owner: str, **values: object) -> None:
    """Raise ConfigError naming the first value that is not a positive int."""
    check_ints_at_least(owner, 1, **values)


def check_probability(owner: str, name: str, value: float) -> float:
    """``float(value)`` when it is a probability in [0, 1) (a dropout rate); ConfigError otherwise."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not 0.0 <= value < 1.0:
        raise ConfigError(f"{owner}: {name} must be a probability in [0, 1), got {value!r}")
    return float(value)


def as_tensor(
    value: object, name: str, device: torch.device | str | None = None, *, sequences: bool = False
) -> torch.Tensor:
    """``value`` as a tensor (numpy arrays without a copy, on the CPU), moved to ``device`` when given.

    With ``sequences``, lists and tuples of numbers are accepted too. Raises InputArrayError naming
    ``name`` for anything else.
    """
    if isinstance(value, np.ndarray):
        value = torch.from_numpy(np.ascontiguousarray(value))
    elif sequences and isinstance(value, list | tuple):
        value = torch.as_tensor(value)
    if not isinstance(value, torch.Tensor):
        kinds = "a numpy array, torch tensor or list" if sequences else "a numpy array or torch tensor"
        raise InputArrayError(f"{name}: expected {kinds}, got {type(value).__name__}")
    return value if device is None else value.to(device)
