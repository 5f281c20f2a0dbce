"""The thread budget the engine's pools are sized by."""

import os
import subprocess
import sys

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
    assert threads.budget(10_000) == threads.cores() >= 1


@pytest.mark.skipif(not hasattr(os, "sched_setaffinity"), reason="no CPU affinity here")
def test_a_process_pinned_to_one_core_sizes_its_pools_for_one():
    """As under ``taskset -c 0`` or a container's CPU set: not the machine's cores."""
    code = (
        "import os; os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})\n"
        "from pencilstudio.core import threads\n"
        "print(threads.cores(), threads.budget(8))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.split() == ["1", "1"]


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "2"])
def test_a_budget_is_a_whole_number(bad):
    with pytest.raises(ValueError, match="a thread budget is a whole number of at least 1"):
        threads.set_budget(bad)
