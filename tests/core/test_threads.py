"""The thread budget the engine's pools are sized by."""

import os

import pytest

from pencilstudio.core import threads


@pytest.fixture(autouse=True)
def _restore():
    yield
    threads.set_budget(None)


def test_a_pool_takes_the_budget_at_most():
    threads.set_budget(1)
    assert threads.budget(4) == threads.budget(8) == 1
    threads.set_budget(3)
    assert threads.budget(2) == 2 and threads.budget(8) == 3


def test_no_budget_is_every_core_this_process_may_use():
    cores = threads.cores()
    if hasattr(os, "sched_getaffinity"):
        assert cores == len(os.sched_getaffinity(0))
    assert threads.budget(10_000) == cores >= 1


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "2"])
def test_a_budget_is_a_whole_number(bad):
    with pytest.raises(ValueError, match="a thread budget is a whole number of at least 1"):
        threads.set_budget(bad)
