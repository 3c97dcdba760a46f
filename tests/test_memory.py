"""lsn.keep_freed_memory: glibc's malloc thresholds, set only where the user set none."""

from __future__ import annotations

import ctypes.util

import pytest

import lsn
from lsn import memory


class FakeLibc:
    def __init__(self) -> None:
        self.calls: list[tuple[int, int]] = []

        def mallopt(option: int, value: int) -> int:
            self.calls.append((option, value))
            return 1

        self.mallopt = mallopt


@pytest.fixture
def libc(monkeypatch):
    fake = FakeLibc()
    monkeypatch.setattr(memory.ctypes, "CDLL", lambda name: fake)
    for name in memory.USER_SETTINGS:
        monkeypatch.delenv(name, raising=False)
    return fake


def test_both_thresholds_are_set_in_glibcs_options(libc):
    assert lsn.keep_freed_memory() is True
    assert libc.calls == [(-3, memory.MMAP_THRESHOLD), (-1, memory.TRIM_THRESHOLD)]
    assert memory.MMAP_THRESHOLD > 32 << 20  # above glibc's largest dynamic threshold


@pytest.mark.parametrize("name", memory.USER_SETTINGS)
def test_the_users_own_malloc_settings_stand(libc, monkeypatch, name):
    monkeypatch.setenv(name, "1048576")
    assert lsn.keep_freed_memory() is False
    assert libc.calls == []


def test_without_mallopt_nothing_is_set(monkeypatch):
    for name in memory.USER_SETTINGS:
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setattr(memory.ctypes, "CDLL", lambda name: object())  # a libc without it
    assert lsn.keep_freed_memory() is False

    def missing(name):
        raise OSError(f"{name}: cannot open shared object file")

    monkeypatch.setattr(memory.ctypes, "CDLL", missing)
    assert lsn.keep_freed_memory() is False


def test_the_lsn_command_sets_it(libc, capsys):
    from lsn.cli import main

    assert libc.calls == []
    assert main(["list"]) == 0
    assert libc.calls == [(-3, memory.MMAP_THRESHOLD), (-1, memory.TRIM_THRESHOLD)]


@pytest.mark.skipif(ctypes.util.find_library("c") is None, reason="no C library found")
def test_the_real_call_returns_a_verdict():
    assert memory.keep_freed_memory() in (True, False)
