"""``ArrayCache``: arrays computed once per frame, kept in memory and on disk.

The transforms that are costly and deterministic given a frame (SLIC superpixels, a
classical matcher's proxy labels) run on the whole frame before the random crops and
cache what they computed here. A key is a digest of everything the result depends on,
the frame's pixels included (:func:`digest`), so a changed image or setting is never served
a stale result. On disk each entry is one ``.npz`` file, written atomically: DataLoader
workers and later runs share the folder, and a corrupt or mismatched file is computed
again and replaced.
"""

from __future__ import annotations

import hashlib
import io
import zipfile
from collections import OrderedDict
from pathlib import Path
from typing import Callable, Mapping

import numpy as np
from torch import Tensor

from lsn.errors import InputError
from lsn.files import atomic_write_bytes

Arrays = dict[str, np.ndarray]


def digest(*parts: object) -> str:
    """A 32-hex-digit blake2b digest of ``parts``: tensors and arrays by their shape, dtype
    and bytes, anything else by its ``repr``."""
    h = hashlib.blake2b(digest_size=16)
    for part in parts:
        if isinstance(part, Tensor):
            part = part.detach().cpu().contiguous().numpy()
        if isinstance(part, np.ndarray):
            part = np.ascontiguousarray(part)
            h.update(f"{part.shape}\0{part.dtype}\0".encode())
            h.update(part.tobytes())
        else:
            h.update(repr(part).encode())
        h.update(b"\1")
    return h.hexdigest()


class ArrayCache:
    """Named arrays by key: the ``max_cached`` most recent in memory, all of them in
    ``folder`` when one is given (``<key>.npz``).

    Attributes:
        hits, misses: counts of results served (from memory or disk) and computed.
    """

    def __init__(self, folder: str | Path | None = None, max_cached: int = 1024):
        if int(max_cached) < 0:
            raise InputError(f"max_cached: expected a number >= 0, got {max_cached}")
        self.folder = Path(folder) if folder is not None else None
        self.max_cached = int(max_cached)
        self._memory: OrderedDict[str, Arrays] = OrderedDict()
        self.hits = 0
        self.misses = 0

    def _read(self, key: str, expect: Callable[[Arrays], bool]) -> Arrays | None:
        if self.folder is None:
            return None
        path = self.folder / f"{key}.npz"
        if not path.is_file():
            return None
        try:
            with np.load(path, allow_pickle=False) as stored:
                arrays = {name: stored[name] for name in stored.files}
        except (OSError, ValueError, EOFError, zipfile.BadZipFile):
            return None  # corrupt: computed again and replaced
        return arrays if expect(arrays) else None

    def get(self, key: str, compute: Callable[[], Mapping[str, np.ndarray]],
            expect: Callable[[Arrays], bool] = lambda arrays: True) -> Arrays:
        """The arrays of ``key``: from memory, else from disk when ``expect(arrays)`` holds,
        else ``compute()`` (stored in both)."""
        arrays = self._memory.get(key)
        if arrays is None:
            arrays = self._read(key, expect)
        if arrays is None:
            self.misses += 1
            arrays = {name: np.asarray(value) for name, value in compute().items()}
            if self.folder is not None:
                buffer = io.BytesIO()
                np.savez(buffer, **arrays)
                atomic_write_bytes(self.folder / f"{key}.npz", buffer.getvalue())
        else:
            self.hits += 1
        if self.max_cached:
            self._memory[key] = arrays
            self._memory.move_to_end(key)
            while len(self._memory) > self.max_cached:
                self._memory.popitem(last=False)
        return arrays

    def __repr__(self) -> str:
        return f"ArrayCache(folder={str(self.folder) if self.folder else None!r})"
