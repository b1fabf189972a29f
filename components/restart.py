"""The one restart policy: what happens when a process exits, on either clock.

The wall-clock supervisor (:mod:`deploy.supervisor`) and the simulated runtime
(:class:`components.runtime.SimRuntime`) both ask :meth:`RestartPolicy.after_exit`, so a
process that dies is restarted (or given up on) by the same rule and after the same backoff
whichever clock runs it (deploy/profiles/README.md, "Restart").
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

RESTARTS = ("no", "on-failure", "always")


@dataclass(frozen=True)
class RestartPolicy:
    """A process's ``restart``, ``max_restarts``, ``backoff_s`` and ``backoff_max_s``.

    ``restart`` is ``no``, ``on-failure`` (a non-zero exit or a signal) or ``always``.
    """

    restart: str = "on-failure"
    max_restarts: int = 3
    backoff_s: float = 0.5
    backoff_max_s: float = 8.0

    @classmethod
    def of(cls, spec: Any) -> RestartPolicy:
        """The policy of a profile's process spec (its four fields of the same names)."""
        return cls(spec.restart, spec.max_restarts, spec.backoff_s, spec.backoff_max_s)

    def delay(self, restarts: int) -> float:
        """Seconds before restart number ``restarts + 1``: ``backoff_s * 2**restarts``,
        capped at ``backoff_max_s``."""
        return min(self.backoff_s * 2.0**restarts, self.backoff_max_s)

    def after_exit(self, restarts: int, failure: bool) -> tuple[str, float]:
        """What follows an exit, after ``restarts`` restarts so far.

        Returns ``("backoff", delay)`` to restart in ``delay`` seconds; ``("exited", 0.0)``
        when a clean exit is not restarted; ``("failed", 0.0)`` when a failure is not
        restarted (``no``) or the restart limit is reached (down for good).
        """
        wanted = self.restart == "always" or (self.restart == "on-failure" and failure)
        if not wanted:
            return ("failed" if failure else "exited"), 0.0
        if restarts >= self.max_restarts:
            return "failed", 0.0
        return "backoff", self.delay(restarts)
