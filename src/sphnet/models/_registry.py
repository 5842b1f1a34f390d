"""The model registry: presets are factories registered by name."""

from __future__ import annotations

import difflib
from collections.abc import Callable
from typing import Any

import torch

from sphnet.errors import ConfigError

_REGISTRY: dict[str, Callable[..., torch.nn.Module]] = {}


def register_model(fn: Callable[..., torch.nn.Module]) -> Callable[..., torch.nn.Module]:
    """Register a factory under its function name (decorator)."""
    name = fn.__name__
    if name in _REGISTRY:
        raise RuntimeError(f"model '{name}' is registered twice")
    _REGISTRY[name] = fn
    return fn


def list_models() -> list[str]:
    """Names of all registered models, sorted."""
    return sorted(_REGISTRY)


def create_model(name: str, **overrides: Any) -> torch.nn.Module:
    """Build the registered model ``name``; keyword overrides replace preset values (``None`` is dropped)."""
    if name not in _REGISTRY:
        close = difflib.get_close_matches(name, list(_REGISTRY), n=1)
        hint = f"; did you mean '{close[0]}'?" if close else ""
        raise ConfigError(f"unknown model '{name}'{hint} (known: {', '.join(list_models()) or 'none'})")
    kwargs = {k: v for k, v in overrides.items() if v is not None}
    return _REGISTRY[name](**kwargs)
