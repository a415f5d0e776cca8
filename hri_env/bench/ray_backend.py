"""Run the benchmark's grid on Ray: a local Ray on this machine, or an existing cluster.

Needs the ``[ray]`` extra. :class:`RayBackend` is a :data:`~hri_env.bench.runner.Backend`:
it starts one actor per worker (``config.jobs``, one CPU each), each holding the same
per-process state as a process-pool worker (one env per env id, the loaded policies), and
keeps one run in flight per actor, so an interrupted sweep loses at most ``jobs`` runs.
A run gives the same record on either backend: the episode only depends on its seed.

A local Ray (no address, or an address on the loopback interface) is kept on 127.0.0.1:
every Ray server binds there and nothing is sent to another address. A cluster address is
the cluster's own network (``ray start --head --node-ip-address ...``, docs/benchmark.md).
Usage statistics are off in both cases.
"""

from __future__ import annotations

import importlib.util
import ipaddress
import logging
import os
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

from hri_env.bench.runner import (
    BenchmarkConfig,
    Finish,
    Result,
    RunFailure,
    Task,
    init_worker,
    run_in_worker,
    task_chunks,
)

LOOPBACK = "127.0.0.1"
"""The only address a local Ray binds and talks to."""

RAY_ENVIRONMENT: dict[str, str] = {"RAY_USAGE_STATS_ENABLED": "0"}
"""Set before Ray is imported, whatever the address: no usage statistics."""

LOCAL_RAY_ENVIRONMENT: dict[str, str] = {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0"}
"""Set before Ray is imported for a local Ray. On Linux Ray otherwise takes the address of
the interface that routes outwards as the node's (``_node_ip_address="127.0.0.1"`` alone
is turned into it) and binds its servers there; with this Ray uses the loopback address."""

MISSING_RAY = "the Ray backend needs the [ray] extra (pip install 'hri_env[ray]')"
"""The error when Ray is not installed."""


def is_local(address: str | None) -> bool:
    """Whether ``address`` (``HOST:PORT``, ``ray://HOST:PORT``, None) is this machine's loopback.

    Example:
        >>> is_local(None), is_local("127.0.0.1:6379"), is_local("10.0.0.5:6379")
        (True, True, False)
    """
    if address is None:
        return True
    host = address.split("://", 1)[-1].rsplit(":", 1)[0].strip("[]")
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def ray_available() -> bool:
    """Whether Ray can be imported (without importing it: that must wait for the settings)."""
    try:
        return importlib.util.find_spec("ray") is not None
    except ImportError:
        return False


def import_ray(local: bool) -> Any:
    """Import Ray with :data:`RAY_ENVIRONMENT` (and :data:`LOCAL_RAY_ENVIRONMENT`) set.

    Raises:
        ImportError: :data:`MISSING_RAY` when Ray is not installed.
        RuntimeError: For a local Ray when Ray was imported before without the loopback
            setting (it would bind to an outward interface).
    """
    os.environ.update(RAY_ENVIRONMENT)
    if local:
        os.environ.update(LOCAL_RAY_ENVIRONMENT)
    try:
        import ray
        from ray._private import ray_constants
    except ImportError as exc:
        raise ImportError(MISSING_RAY) from exc
    if local and getattr(ray_constants, "ENABLE_RAY_CLUSTER", False):
        raise RuntimeError(
            "Ray was imported before hri_env could keep it on the loopback interface; set "
            "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0 in the environment before Python starts"
        )
    return ray


@contextmanager
def ray_session(address: str | None = None, num_cpus: int | None = None) -> Iterator[Any]:
    """Ray, connected: started here when ``address`` is None, else the cluster at ``address``.

    A Ray already initialized in this process (a test session's) is used as it is and left
    running; one started or connected here is shut down at the end.

    Args:
        address: A running cluster (``HOST:PORT`` of its head, or ``auto``); None starts a
            local Ray on 127.0.0.1.
        num_cpus: CPUs of a local Ray (None: all of this machine's).

    Yields:
        The ``ray`` module.

    Raises:
        ImportError: Without the ``[ray]`` extra.
        RuntimeError: If a local Ray is not on the loopback interface.
        ConnectionError: If no cluster answers at ``address``.
    """
    local = is_local(address)
    ray = import_ray(local)
    owned = not ray.is_initialized()
    if owned:
        options: dict[str, Any] = {"log_to_driver": False, "logging_level": logging.WARNING}
        if local:
            options["_node_ip_address"] = LOOPBACK
        if address is None:
            ray.init(num_cpus=num_cpus, include_dashboard=False, **options)
        else:
            ray.init(address=address, **options)
    try:
        node = ray.util.get_node_ip_address()
        if local and node != LOOPBACK:
            raise RuntimeError(f"the local Ray runs on {node}, not on {LOOPBACK}")
        yield ray
    finally:
        if owned:
            ray.shutdown()


def cluster_cpus(ray: Any) -> int:
    """The CPUs of the connected Ray cluster (at least 1)."""
    return max(1, int(ray.cluster_resources().get("CPU", 1)))


class _RunActor:
    """A Ray actor with a process-pool worker's state; each method call is one chunk."""

    def __init__(self, config: BenchmarkConfig) -> None:
        init_worker(config)

    def run(self, tasks: list[Task]) -> list[Result]:
        return run_in_worker(tasks)


@dataclass(frozen=True)
class RayBackend:
    """The benchmark's :data:`~hri_env.bench.runner.Backend` on Ray.

    Attributes:
        address: The cluster (None: a local Ray on 127.0.0.1, see :func:`ray_session`).
        num_cpus: CPUs of a local Ray (None: this machine's).
    """

    address: str | None = None
    num_cpus: int | None = None

    def __call__(
        self, config: BenchmarkConfig, tasks: list[tuple[str, int]], finish: Finish
    ) -> None:
        """Run ``tasks`` on ``config.jobs`` actors; every task is finished exactly once."""
        with ray_session(self.address, self.num_cpus) as ray:
            run_on_actors(ray, config, tasks, finish)


def run_on_actors(
    ray: Any, config: BenchmarkConfig, tasks: list[tuple[str, int]], finish: Finish
) -> None:
    """Run ``tasks`` on ``min(config.jobs, chunks)`` actors of a connected Ray.

    Each actor runs a chunk of :func:`~hri_env.bench.runner.task_chunks` at a time. An
    actor that dies turns its chunk's runs into :class:`RunFailure` s and leaves the pool;
    runs left when no actor is alive fail too, so the call never hangs on a lost worker.
    """
    from ray.exceptions import RayActorError, RayError

    chunks = task_chunks(config, tasks)
    actor_class = ray.remote(num_cpus=1)(_RunActor)
    actors = [actor_class.remote(config) for _ in range(min(config.jobs, len(chunks)))]
    queue = list(reversed(chunks))
    pending: dict[Any, tuple[Any, list[Task]]] = {}

    def submit(actor: Any) -> None:
        if queue:
            chunk = queue.pop()
            pending[actor.run.remote(chunk)] = (actor, chunk)

    def fail(chunk: list[Task], why: str) -> None:
        for task in chunk:
            finish(task, RunFailure(*task, why))

    try:
        for actor in actors:
            submit(actor)
        while pending:
            (ref,), _ = ray.wait(list(pending), num_returns=1)
            actor, chunk = pending.pop(ref)
            try:
                results = ray.get(ref)
            except RayActorError as exc:
                fail(chunk, f"Ray actor died: {exc}")
                continue
            except RayError as exc:
                fail(chunk, f"Ray task failed: {exc}")
            else:
                for task, result in zip(chunk, results, strict=True):
                    finish(task, result)
            submit(actor)
        for chunk in reversed(queue):
            fail(chunk, "no Ray actor was left to run it")
    finally:
        for actor in actors:
            ray.kill(actor)
