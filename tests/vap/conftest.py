"""Shared fixtures of the MM-VAP tests."""

import pytest
import torch


@pytest.fixture(autouse=True)
def _one_thread():
    """Every MM-VAP test runs torch on one thread: the machines are shared and small models gain
    nothing from more, and results do not depend on the thread count."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
