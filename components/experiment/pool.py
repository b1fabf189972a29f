"""The experiments' one worker pool: many simulated runs, each in a process of its own.

Every command that runs the stack many times (``precision``, ``robot``, ``robustness``,
``disturbance``, ``tune``) hands its runs to :func:`run_jobs`. A worker logs only errors: the
components' lines of many parallel runs would drown the command's own progress lines, and
each run's result carries its reason.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any

__all__ = ["quiet", "run_jobs"]


def quiet() -> None:
    """A worker's logging: errors only."""
    logging.basicConfig(level=logging.ERROR)
    logging.disable(logging.WARNING)


def run_jobs(
    fn: Callable[..., Any],
    jobs: Sequence[tuple],
    workers: int,
    done: Callable[[int, Any], None] | None = None,
) -> list[Any]:
    """``fn(*job)`` for each job on ``workers`` processes (in this one when ``workers`` <= 1);
    ``done(i, result)`` as each finishes. The results in job order."""
    results: list[Any] = [None] * len(jobs)

    def finish(i: int, result: Any) -> None:
        results[i] = result
        if done is not None:
            done(i, result)

    if workers <= 1:
        quiet()
        for i, job in enumerate(jobs):
            finish(i, fn(*job))
        return results
    with ProcessPoolExecutor(max_workers=workers, initializer=quiet) as pool:
        futures = {pool.submit(fn, *job): i for i, job in enumerate(jobs)}
        for fut in as_completed(futures):
            finish(futures[fut], fut.result())
    return results
