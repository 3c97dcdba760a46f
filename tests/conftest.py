"""Fixtures of the whole suite."""

import pytest
import torch

# the gate of the tests that need the shared data: skip without it, fail under LSN_REQUIRE_DATA
from shared_data import pytest_configure, pytest_runtest_setup  # noqa: F401


@pytest.fixture(scope="session", autouse=True)
def one_thread():
    """One torch thread for the whole suite, given back at the end. The tensors of the tests
    are tiny: on a loaded 2-core machine every parallel region of two threads waits for a
    descheduled one (10-20x slower). The subprocesses the tests start use ``--threads 1`` too,
    so in-process and subprocess runs compute the same sums, bit for bit."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)
