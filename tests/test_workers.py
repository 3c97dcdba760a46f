"""lsn.workers: pieces of work on single-threaded workers."""

from __future__ import annotations

import threading

import pytest
import torch

from lsn.workers import single_threaded_workers


@pytest.fixture
def two_threads():
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    yield
    torch.set_num_threads(before)


def test_every_piece_once_in_order_on_one_torch_thread_each(two_threads):
    seen, lock = [], threading.Lock()

    def work(k: int) -> tuple[int, int]:
        with lock:
            seen.append(k)
        return k * 10, torch.get_num_threads()

    out = single_threaded_workers(work, 9)
    assert [k for k, _ in out] == [10 * k for k in range(9)]
    assert {threads for _, threads in out} == {1}
    assert sorted(seen) == list(range(9))
    assert torch.get_num_threads() == 2


def test_a_failing_piece_raises_here_and_the_setting_is_restored(two_threads):
    def work(k: int) -> int:
        if k == 3:
            raise ValueError(f"piece {k}")
        return k

    with pytest.raises(ValueError, match="piece 3"):
        single_threaded_workers(work, 6)
    assert torch.get_num_threads() == 2


def test_one_thread_or_one_piece_runs_in_the_caller(two_threads):
    caller = threading.get_ident()
    assert single_threaded_workers(lambda k: threading.get_ident(), 1) == [caller]
    assert single_threaded_workers(lambda k: k, 0) == []
    torch.set_num_threads(1)
    assert set(single_threaded_workers(lambda k: threading.get_ident(), 4)) == {caller}


@pytest.mark.parametrize("mode", ["no_grad", "inference_mode", "autocast", "grad"])
def test_the_workers_take_the_callers_modes(two_threads, mode):
    """Gradients, inference mode and autocast are each thread's own in torch: a worker
    without the caller's would build graphs under no_grad, fail writing an inference
    tensor in place, or compute in float32 under bf16 autocast."""
    x = torch.ones(4, 4, requires_grad=mode == "grad")
    contexts = {"no_grad": torch.no_grad(), "inference_mode": torch.inference_mode(),
                "autocast": torch.autocast("cpu", dtype=torch.bfloat16),
                "grad": torch.enable_grad()}
    with contexts[mode]:
        out = torch.empty(2, 4, 4)

        def work(k: int) -> tuple[bool, bool, torch.dtype]:
            if mode == "inference_mode":
                out[k].copy_(x)  # in place on an inference tensor: inference mode only
            return (torch.is_grad_enabled(), torch.is_inference_mode_enabled(),
                    (x @ x).dtype)

        got = single_threaded_workers(work, 2)
    want = (mode in ("grad", "autocast"), mode == "inference_mode",
            torch.bfloat16 if mode == "autocast" else torch.float32)
    assert got == [want, want]
