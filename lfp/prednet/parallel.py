"""Two inference passes at once (:func:`run_concurrently`): the policy's expert and action
predictors side by side, on one thread each of the caller's intra-op threads.

Networks this small cannot keep two threads busy inside one operator (most of their operators
run on a single thread whatever the setting, being below PyTorch's parallel grain), but two
networks, one per thread, can.
"""

from __future__ import annotations

import contextlib
import os
import threading
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor, wait
from typing import TypeVar

import torch

T = TypeVar("T")
U = TypeVar("U")

_WORKER: tuple[int, ThreadPoolExecutor] | None = None
_WORKER_LOCK = threading.Lock()


def _worker() -> ThreadPoolExecutor:
    """The process's one worker thread (made anew in a forked child, which has none)."""
    global _WORKER
    with _WORKER_LOCK:
        if _WORKER is None or _WORKER[0] != os.getpid():
            _WORKER = (os.getpid(), ThreadPoolExecutor(1, thread_name_prefix="lfp-prednet"))
        return _WORKER[1]


def _with_threads(threads: int, fn: Callable[[], U]) -> U:
    if torch.get_num_threads() != threads:  # the intra-op count is each thread's own
        torch.set_num_threads(threads)
    with torch.inference_mode():  # a thread-local mode: the caller's does not reach the worker
        return fn()


def run_concurrently(first: Callable[[], T], second: Callable[[], U], threads: int | None = None) -> tuple[T, U]:
    """``(first(), second())``: the second on a worker thread (in inference mode) while this one
    runs the first, ``threads`` intra-op threads (default: the caller's count) shared between
    them; with one thread, one after the other. The caller's count is restored whatever happens."""
    before = torch.get_num_threads()
    threads = before if threads is None else threads
    if threads < 2:
        return first(), second()
    theirs = threads // 2
    future = _worker().submit(_with_threads, theirs, second)
    torch.set_num_threads(threads - theirs)
    try:
        mine = first()
    finally:
        torch.set_num_threads(before)
        wait([future])
    return mine, future.result()


@contextlib.contextmanager
def one_thread() -> Iterator[int]:
    """This thread's intra-op count set to one, and restored after; yields the count it had.

    Operators this small run on one thread anyway; when the machine is busy, waking a second
    only to wait for it costs more than it gives."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield threads
    finally:
        torch.set_num_threads(threads)
