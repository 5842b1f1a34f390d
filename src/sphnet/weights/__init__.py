"""Model files shipped inside the package: ``sphnet/weights/<name>.pt`` (sphnet checkpoints).

The bundled model is the checkpoint :data:`DEFAULT_WEIGHTS`; ``sphnet segment``, ``sphnet demo`` and
:meth:`sphnet.inference.Segmenter.from_checkpoint` use it when no ``--model`` / path is given. The files are
found with :mod:`importlib.resources`, so they work from an installed wheel as from a source checkout.
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

from sphnet.errors import CheckpointError

__all__ = ["DEFAULT_WEIGHTS", "available_weights", "bundled_weights_path", "resolve_weights"]

#: Name (file stem) of the bundled model: the high-resolution SphNet (``sphnet_hr128``) reading range,
#: occupancy and depth spread, trained on simulated scans of fixed and randomised sensors, mounts and scenes
#: (docs/models/sphnet_hr128_spread_sim2.md). The earlier bundled models, ``sphnet_hr128_spread_sim`` (the
#: same recipe on the simulator's earlier, sparser foliage), ``sphnet_hr128_sim`` (without the spread
#: channel) and ``sphnet_small_sim``, stay loadable by name (docs/models/).
DEFAULT_WEIGHTS = "sphnet_hr128_spread_sim2"


def _folder() -> Path:
    return Path(str(resources.files(__name__)))


def available_weights() -> list[str]:
    """Names of the model files present in the package folder, sorted (may be empty)."""
    return sorted(p.stem for p in _folder().glob("*.pt"))


def bundled_weights_path(name: str = DEFAULT_WEIGHTS) -> Path:
    """Path of the bundled model file ``sphnet/weights/<name>.pt``.

    Raises:
        CheckpointError: the file is not in the package (for example a checkout made before the model was
            trained); the message lists the files that are there and says how to pass one explicitly.
    """
    path = _folder() / f"{name}.pt"
    if not path.is_file():
        have = ", ".join(available_weights()) or "none"
        raise CheckpointError(
            f"{path}: the bundled model '{name}' is not installed (model files in the package: {have}); "
            "pass a checkpoint explicitly with --model CKPT (Python: Segmenter.from_checkpoint(path))"
        )
    return path


def resolve_weights(path: str | os.PathLike[str] | None) -> Path:
    """The file a model argument names: ``None`` the bundled model, a name of :func:`available_weights`
    (that is not also a file here) that bundled model, anything else the path itself."""
    if path is None:
        return bundled_weights_path()
    if not os.path.exists(path) and str(path) in available_weights():
        return bundled_weights_path(str(path))
    return Path(path)
