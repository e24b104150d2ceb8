"""lfp/prednet/parallel.py: two calls at once on the caller's threads, the caller's setting kept."""

import threading

import pytest
import torch

from lfp_baxter.lfp.prednet import run_concurrently


@pytest.fixture()
def two_threads():
    threads = torch.get_num_threads()
    torch.set_num_threads(2)
    yield
    torch.set_num_threads(threads)


def test_both_results_come_back_and_the_threads_are_restored(two_threads):
    seen = {}

    def second():
        seen["threads"], seen["thread"] = torch.get_num_threads(), threading.get_ident()
        seen["inference"] = torch.is_inference_mode_enabled()
        return torch.zeros(3)

    first, other = run_concurrently(lambda: (torch.get_num_threads(), torch.ones(2)), second)
    assert first[0] == 1 and torch.equal(first[1], torch.ones(2)) and torch.equal(other, torch.zeros(3))
    # Half the threads each, the second on another thread in inference mode; the caller's back after.
    assert seen == {"threads": 1, "thread": seen["thread"], "inference": True}
    assert seen["thread"] != threading.get_ident() and torch.get_num_threads() == 2


def test_a_failure_on_either_side_is_raised_and_the_threads_still_restored(two_threads):
    def fail():
        raise RuntimeError("boom")

    with pytest.raises(RuntimeError, match="boom"):
        run_concurrently(fail, lambda: torch.zeros(1))
    assert torch.get_num_threads() == 2
    with pytest.raises(RuntimeError, match="boom"):
        run_concurrently(lambda: torch.zeros(1), fail)
    assert torch.get_num_threads() == 2


def test_with_one_thread_both_run_here_one_after_the_other():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        order = []
        run_concurrently(lambda: order.append(("first", threading.get_ident())),
                         lambda: order.append(("second", threading.get_ident())))
        assert order == [("first", threading.get_ident()), ("second", threading.get_ident())]
    finally:
        torch.set_num_threads(threads)


def test_one_thread_sets_one_and_gives_back_the_callers_count(two_threads):
    from lfp_baxter.lfp.prednet.parallel import one_thread

    with one_thread() as threads:
        assert threads == 2 and torch.get_num_threads() == 1
        torch.set_num_threads(3)  # whatever happens inside
    assert torch.get_num_threads() == 2
    with pytest.raises(RuntimeError), one_thread():
        raise RuntimeError
    assert torch.get_num_threads() == 2


def test_the_thread_budget_can_be_given_and_the_callers_count_is_kept(two_threads):
    torch.set_num_threads(1)  # e.g. a caller that keeps its own arithmetic on one thread
    seen = []
    run_concurrently(lambda: seen.append(torch.get_num_threads()), lambda: seen.append(torch.get_num_threads()),
                     threads=4)
    assert sorted(seen) == [2, 2] and torch.get_num_threads() == 1
