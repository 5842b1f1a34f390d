"""Shared fixtures of the test suite."""

import contextlib
from collections.abc import Iterator
from pathlib import Path

import pytest
import torch


@contextlib.contextmanager
def _torch_threads(n: int) -> Iterator[None]:
    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


@pytest.fixture
def one_torch_thread():
    """One intra-op thread: small networks are latency-bound, and on a shared 2-core machine two threads
    spin against each other (measured 20-30x slower)."""
    with _torch_threads(1):
        yield


@pytest.fixture(scope="module")
def one_torch_thread_for_module():
    """:func:`one_torch_thread` for module-scoped fixtures, which are made before a test's own fixtures."""
    with _torch_threads(1):
        yield


@pytest.fixture(scope="session")
def simulated_dataset(tmp_path_factory: pytest.TempPathFactory):
    """``simulated_dataset(sensors, scans=2, seed=0)`` -> root of a simulated urban dataset in the
    SemanticKITTI layout (one sequence per sensor), written once per session for each argument set."""
    from sphnet.data.simulate import write_dataset

    made: dict[tuple, Path] = {}

    def make(sensors: tuple[str, ...] | list[str] = ("vlp16",), scans: int = 2, seed: int = 0) -> Path:
        key = (tuple(sensors), scans, seed)
        if key not in made:
            root = tmp_path_factory.mktemp("sim-" + "-".join(sensors))
            write_dataset(root, list(sensors), scans=scans, seed=seed, progress=False)
            made[key] = root
        return made[key]

    return make


@pytest.fixture(scope="session")
def tiny_checkpoint(tmp_path_factory: pytest.TempPathFactory):
    """``tiny_checkpoint(path=None, **parts)`` -> a checkpoint of an untrained ``sphnet_tiny`` (weights of
    seed 0, the sphere at bandwidth 8, training sensors vlp16); ``parts`` replace checkpoint parts. Without
    arguments the same file is returned every time."""
    from sphnet.checkpoint import save_checkpoint
    from sphnet.models import create_model
    from sphnet.projection import SphericalProjection

    default: list[Path] = []

    def make(path: Path | None = None, **parts: object) -> Path:
        if path is None and not parts and default:
            return default[0]
        torch.manual_seed(0)
        target = path if path is not None else tmp_path_factory.mktemp("ckpt") / "tiny.pt"
        checkpoint = {
            "model": {"name": "sphnet_tiny", "kwargs": {}},
            "state_dict": create_model("sphnet_tiny").state_dict(),
            "projection": SphericalProjection(8),
            "sensors": ["vlp16"],
            **parts,
        }
        save_checkpoint(target, **checkpoint)
        if path is None and not parts:
            default.append(target)
        return target

    return make
