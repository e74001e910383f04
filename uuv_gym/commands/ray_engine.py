"""Ray as the commands' distributed engine: one place that starts or joins Ray, limits
each task's threads, and runs a list of tasks with retries and a progress bar.

``uuv-gym bench --ray`` and ``uuv-gym experiment`` use it. Without an address a local
Ray instance is started on this machine with ``workers`` CPUs (default: all cores) and
stopped at the end; with ``address`` (``auto`` or ``HOST:PORT``) an existing cluster is
joined, whose nodes must have the same ``uuv-gym`` installed (start one with ``ray start
--head`` on the first machine and ``ray start --address=HEAD:6379`` on the others).

Every task runs with :data:`THREAD_ENV` set (one thread for torch, JAX/XLA, OpenMP and
BLAS unless ``threads`` says otherwise) and declares ``num_cpus=threads``, so Ray never
places more busy threads on a node than it has cores. Tasks get the Rust batch's thread
count as an argument: the core has no global pool.

Ray is the optional extra ``ray`` (``pip install 'uuv-gym[ray]'``); without it the
commands fail with a :class:`~uuv_gym.commands.report.UserError` that says so.
"""

from __future__ import annotations

import os
import time
from contextlib import contextmanager
from dataclasses import dataclass
from types import ModuleType
from typing import Any, Callable, Iterator, Optional, Sequence, TextIO

from uuv_gym.commands.report import UserError, progress_bar

__all__ = [
    "RAY_MISSING",
    "RaySession",
    "import_ray",
    "ray_session",
    "run_tasks",
    "thread_env",
]

#: The message when Ray is not installed.
RAY_MISSING = (
    "Ray is not installed; install the extra with: pip install 'uuv-gym[ray]' "
    "(or pip install 'ray>=2.40')"
)


def import_ray() -> ModuleType:
    """``import ray``, or a :class:`UserError` saying how to install it."""
    try:
        import ray
    except ImportError:
        raise UserError(RAY_MISSING) from None
    return ray


def thread_env(threads: int = 1) -> dict[str, str]:
    """Environment variables that limit torch, JAX/XLA, OpenMP and BLAS to ``threads``
    threads in a task (set before those libraries are imported in the worker)."""
    n = str(max(1, int(threads)))
    return {
        "OMP_NUM_THREADS": n,
        "MKL_NUM_THREADS": n,
        "OPENBLAS_NUM_THREADS": n,
        "NUMEXPR_NUM_THREADS": n,
        "XLA_FLAGS": (
            "--xla_cpu_multi_thread_eigen=false "
            f"intra_op_parallelism_threads={n}"
        ),
        "UUV_GYM_TASK_THREADS": n,
        # Keeps JAX on the CPU and quiet about a missing GPU.
        "JAX_PLATFORMS": "cpu",
        "TF_CPP_MIN_LOG_LEVEL": "2",
    }


@dataclass
class RaySession:
    """A started or joined Ray instance.

    Attributes
    ----------
    ray : module
        The ``ray`` module.
    address : str or None
        The joined cluster's address, ``None`` for the local instance.
    cpus : int
        CPUs the instance offers.
    startup_seconds : float
        Wall time of ``ray.init``.
    threads : int
        Threads per task.
    """

    ray: ModuleType
    address: Optional[str]
    cpus: int
    startup_seconds: float
    threads: int


def _check_workers(workers: Optional[int]) -> None:
    if workers is not None and (
        isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= 4096
    ):
        raise UserError(f"invalid --workers: got {workers!r}; allowed: an integer from 1 to 4096")


@contextmanager
def ray_session(
    address: Optional[str] = None,
    workers: Optional[int] = None,
    threads: int = 1,
    extra_env: Optional[dict[str, str]] = None,
) -> Iterator[RaySession]:
    """Starts a local Ray instance (``address=None``) or joins ``address``; shuts it down
    on exit.

    Parameters
    ----------
    address : str, optional
        ``None`` for a local instance, ``"auto"`` or ``"HOST:PORT"`` for a cluster.
    workers : int, optional
        CPUs of the local instance (default ``os.cpu_count()``); ignored for a cluster
        (whose size is its own).
    threads : int
        Threads per task (exported to the workers through :func:`thread_env`).
    extra_env : dict, optional
        More environment variables for the workers.

    Raises
    ------
    UserError
        When Ray is missing, ``workers`` is invalid or the cluster cannot be joined.
    """
    _check_workers(workers)
    ray = import_ray()
    env = {**thread_env(threads), **(extra_env or {})}
    # Workers must import this very package (an editable install, a source tree on
    # PYTHONPATH): pass the driver's import path on.
    pkg_root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    env["PYTHONPATH"] = os.pathsep.join(
        p for p in [pkg_root, os.environ.get("PYTHONPATH", "")] if p
    )
    kwargs: dict[str, Any] = {
        "runtime_env": {"env_vars": env},
        "include_dashboard": False,
        "log_to_driver": True,
        "logging_level": "ERROR",
    }
    if address is None:
        kwargs["num_cpus"] = workers or os.cpu_count() or 1
    else:
        kwargs["address"] = address
    t0 = time.perf_counter()
    try:
        ray.init(**kwargs)
    except (ConnectionError, RuntimeError, ValueError) as exc:
        where = "a local Ray instance" if address is None else f"the Ray cluster at {address!r}"
        raise UserError(f"cannot start or join {where}: {exc}") from None
    startup = time.perf_counter() - t0
    try:
        cpus = int(ray.cluster_resources().get("CPU", 1))
        yield RaySession(ray, address, cpus, startup, max(1, int(threads)))
    finally:
        ray.shutdown()


def run_tasks(
    session: RaySession,
    fn: Callable[..., Any],
    calls: Sequence[tuple[Any, ...]],
    max_retries: int = 3,
    progress: Optional[TextIO] = None,
    unit: str = " tasks",
    labels: Optional[Sequence[str]] = None,
    on_done: Optional[Callable[[int, Any], None]] = None,
) -> list[Any]:
    """Runs ``fn(*args)`` for every ``args`` in ``calls`` as Ray tasks; returns the
    results in the order of ``calls``.

    Parameters
    ----------
    session : RaySession
        From :func:`ray_session`.
    fn : callable
        A module-level function (Ray pickles it by reference).
    calls : sequence of tuple
        Positional arguments of each task.
    max_retries : int
        Ray's retries of a task whose worker died (a crash, an ``os._exit``, an
        out-of-memory kill). Exceptions raised by ``fn`` are not retried.
    progress : text stream, optional
        Where to draw a bar of finished tasks.
    unit : str
        The bar's unit.
    labels : sequence of str, optional
        Task names, for the bar and error messages.
    on_done : callable, optional
        Called in the driver as ``on_done(index, result)`` as each task finishes.

    Raises
    ------
    RuntimeError
        Naming the task, when a task failed for good.
    """
    ray = session.ray
    remote = ray.remote(num_cpus=session.threads, max_retries=max_retries)(fn)
    refs = [remote.remote(*args) for args in calls]
    index = {ref: i for i, ref in enumerate(refs)}
    results: list[Any] = [None] * len(refs)
    bar = progress_bar(len(refs), progress, unit)
    pending = list(refs)
    try:
        while pending:
            done, pending = ray.wait(pending, num_returns=1, timeout=0.5)
            for ref in done:
                i = index[ref]
                try:
                    results[i] = ray.get(ref)
                except Exception as exc:  # noqa: BLE001 - reported with the task's name
                    name = labels[i] if labels is not None else f"task {i}"
                    cause = getattr(exc, "cause", None) or exc
                    raise RuntimeError(f"{name} failed: {type(cause).__name__}: {cause}") from None
                if on_done is not None:
                    on_done(i, results[i])
                if bar is not None:
                    if labels is not None:
                        bar.set_description_str(labels[i], refresh=False)
                    bar.update(1)
    except BaseException:
        for ref in pending:
            ray.cancel(ref, force=True)
        raise
    finally:
        if bar is not None:
            bar.close()
    return results

