"""In-memory caches of tensors (tables, index maps) shared across calls."""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import TypeVar

import torch

T = TypeVar("T")


def tensor_cache(maxsize: int = 32) -> Callable[[Callable[..., T]], Callable[..., T]]:
    """``functools.lru_cache`` for functions that build tensors.

    The build runs with inference mode switched off: a table first built inside ``torch.inference_mode()``
    (as inference does) would otherwise be an inference tensor, which autograd refuses to save, and every
    later training step through the cache would fail.
    """

    def decorate(fn: Callable[..., T]) -> Callable[..., T]:
        @functools.wraps(fn)
        def build(*args, **kwargs) -> T:
            with torch.inference_mode(False):
                return fn(*args, **kwargs)

        return functools.lru_cache(maxsize=maxsize)(build)

    return decorate
