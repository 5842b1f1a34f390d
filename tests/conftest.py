"""Shared fixtures of the test suite."""

import pytest
import torch


@pytest.fixture
def one_torch_thread():
    """One intra-op thread: small networks are latency-bound, and on a shared 2-core machine two threads
    spin against each other (measured 20-30x slower)."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
