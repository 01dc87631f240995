"""Independent tasks on a Ray cluster (``--ray ADDRESS|local``; the ``ray`` extra).

``cftraj simulate`` sends its simulation runs and ``cftraj benchmark`` its units (a model
variant on a training split and seed: train, then evaluate) as Ray tasks.  Each task
writes its own files, as it does on one machine, so the folders must be on a path every
node sees (a shared filesystem mounted at the same path); only small summaries travel
back to the driver.  A task whose worker dies is retried by Ray (``retries``); a task
that raises is reported by the driver, with the others going on.

Ray is imported only here and only when asked for, so nothing else needs it.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any

from cftraj.errors import CftrajError

#: Times Ray runs a task again after its worker process died (killed, out of memory).
RETRIES = 2


def ray_module() -> Any:
    """The ``ray`` package, or an error naming the extra that installs it."""
    try:
        import ray
    except ImportError:
        raise CftrajError(
            "--ray needs Ray, an optional dependency: pip install 'cftraj[ray]'"
        ) from None
    return ray


@contextmanager
def ray_session(address: str, num_cpus: int | None = None) -> Iterator[Any]:
    """Connected to the cluster at ``address`` (``local``: a Ray instance started on this
    machine with ``num_cpus`` CPUs, stopped on leaving), yielding the ``ray`` module."""
    ray = ray_module()
    started = not ray.is_initialized()
    if started:
        kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
        try:
            if address == "local":
                ray.init(num_cpus=num_cpus, **kwargs)
            else:
                ray.init(address=address, **kwargs)
        except (ConnectionError, ValueError, RuntimeError) as exc:
            raise CftrajError(f"--ray {address}: cannot connect ({exc})") from None
    try:
        yield ray
    finally:
        if started:
            ray.shutdown()


def run_tasks(
    fn: Callable[..., Any],
    calls: Sequence[tuple[Any, ...]],
    *,
    cpus: float = 1,
    gpus: float = 0,
    retries: int = RETRIES,
) -> Iterator[tuple[int, Any, BaseException | None]]:
    """Run ``fn(*call)`` for every call as a Ray task with ``cpus`` and ``gpus`` each,
    yielding ``(index of the call, result, None)`` or ``(index, None, error)`` as each
    finishes (in any order).  Needs an open :func:`ray_session`."""
    ray = ray_module()
    if cpus <= 0 or gpus < 0:
        raise CftrajError(f"a task needs some CPU and no negative GPU (cpus {cpus}, gpus {gpus})")
    remote = ray.remote(num_cpus=cpus, num_gpus=gpus, max_retries=retries)(fn)
    index = {remote.remote(*call): i for i, call in enumerate(calls)}
    pending = list(index)
    try:
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            ref = done[0]
            try:
                yield index[ref], ray.get(ref), None
            except Exception as exc:  # a task's own error, or its worker lost for good
                yield index[ref], None, _cause(exc)
    finally:
        for ref in pending:  # the driver stopped early (an error, Ctrl-C): drop the rest
            ray.cancel(ref, force=True)


def _cause(exc: BaseException) -> BaseException:
    """A task's own exception where Ray wraps it (``RayTaskError``), else Ray's."""
    cause = getattr(exc, "cause", None)
    return cause if isinstance(cause, BaseException) else exc
