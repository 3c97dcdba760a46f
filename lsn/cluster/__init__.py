"""Running work on a Ray cluster (``pip install 'lsn[ray]'``): :class:`RayCluster`.

Generic: it runs a picklable module-level function once per argument as Ray tasks and
gives back their results; what the tasks do (``lsn infer --ray``: each task one
``--shard I/N`` of the run, :mod:`lsn.commands.infer`) is the caller's. A task asks for one
CPU, and one GPU where the caller says so (the cluster then runs as many at once as it has
GPUs).
"""

from __future__ import annotations

from typing import Any, Callable

from lsn.errors import InputError


def _ray():
    try:
        import ray
    except ImportError:
        raise InputError("--ray: running on a Ray cluster needs ray: pip install "
                         "'lsn[ray]'") from None
    return ray


class RayCluster:
    """The Ray cluster at ``address`` (``"auto"``, ``"ray://HOST:10001"``; None: the one
    this process is connected to already, else the one ``RAY_ADDRESS`` names, else a new
    local one of this machine's cores), connected on entering and disconnected on leaving
    where it connected (a context manager)."""

    def __init__(self, address: str | None = None) -> None:
        self.address = address
        self._connected = False

    def __enter__(self) -> "RayCluster":
        ray = _ray()
        if not ray.is_initialized():
            try:
                ray.init(address=self.address, log_to_driver=True)
            except Exception as error:  # ray's own, for an address it cannot reach or read
                raise InputError(f"--ray: expected a Ray cluster's address ('auto', "
                                 f"ray://HOST:10001), got {self.address!r}, which Ray cannot "
                                 f"connect to ({type(error).__name__}: "
                                 f"{' '.join(str(error).split())[:200]})") from None
            self._connected = True
        return self

    def __exit__(self, *exc) -> None:
        if self._connected:
            _ray().shutdown()

    def slots(self, gpus: bool) -> int:
        """How many tasks of :meth:`map` the cluster runs at once: its GPUs (``gpus``) or
        its CPUs (0: none)."""
        return int(_ray().cluster_resources().get("GPU" if gpus else "CPU", 0))

    def map(self, function: Callable[[Any], Any], arguments: list, gpus: bool = False
            ) -> list:
        """``[function(a) for a in arguments]``, each call a Ray task (one GPU each with
        ``gpus``, else one CPU), in the order of ``arguments``; an exception in a task is
        raised here."""
        ray = _ray()
        task = ray.remote(num_gpus=1 if gpus else 0, num_cpus=1, max_retries=0)(function)
        return ray.get([task.remote(argument) for argument in arguments])
