"""Many small pieces of work on single-threaded workers, for the loops of small operations
that torch's threads make wait.

A torch operation on the CPU splits its work among torch's threads and waits for all of
them at its end. A few hundred microseconds of work an operation (a row of the soft-argmin,
a block of the learned merge's pixels) then costs as much in waiting as in working, and on
a loaded machine (another process on a core; ``lsn infer``'s reader and writer threads)
each wait can last one of the scheduler's time slices: session 17 measured the soft-argmin's
rows of a KITTI frame at 2.7-4.9 s on two busy cores against 0.08 s idle. Pieces taken one
by one by as many single-threaded workers as torch has threads never wait for each other:
the same work, each piece's operations the same on one thread (the same values, where an
operation's result does not depend on how many threads share it). The workers also run a
few independent pieces of NumPy, SciPy and OpenCV work side by side, as many as torch's
threads allow, where those libraries let go of Python's lock (the merge's evidence,
:func:`lsn.merging.evidence.evidence`).
"""

from __future__ import annotations

import threading
from concurrent.futures import ThreadPoolExecutor
from typing import Callable, TypeVar

import torch

T = TypeVar("T")


def single_threaded_workers(work: Callable[[int], T], count: int) -> list[T]:
    """``[work(k) for k in range(count)]``, on ``torch.get_num_threads()`` workers, each
    taking the next ``k`` when it is free and running its torch operations on one thread
    (torch's setting is 1 while they run, restored after, also when a piece fails; its
    error is raised here), in the caller's modes (inference mode, gradients, the CPU's
    autocast: each thread's own in torch). With one thread, or fewer than two pieces, the loop runs here.

    Example:
        >>> single_threaded_workers(lambda k: k * k, 4)
        [0, 1, 4, 9]
    """
    threads = torch.get_num_threads()
    if threads == 1 or count < 2:
        return [work(k) for k in range(count)]
    out: list = [None] * count
    turn = iter(range(count))
    lock = threading.Lock()
    # torch's modes are the calling thread's own: the workers take the caller's
    inference, grad = torch.is_inference_mode_enabled(), torch.is_grad_enabled()
    autocast = torch.is_autocast_enabled("cpu"), torch.get_autocast_dtype("cpu")

    def worker() -> None:
        with torch.inference_mode(inference), torch.set_grad_enabled(grad), \
                torch.autocast("cpu", dtype=autocast[1], enabled=autocast[0]):
            while True:
                with lock:
                    k = next(turn, None)
                if k is None:
                    return
                out[k] = work(k)

    torch.set_num_threads(1)
    try:
        with ThreadPoolExecutor(min(threads, count)) as pool:
            for future in [pool.submit(worker) for _ in range(min(threads, count))]:
                future.result()
    finally:
        torch.set_num_threads(threads)
    return out
