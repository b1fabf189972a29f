"""``ddr-estimator``: ``vision/pose`` -> ``estimate`` (Kalman filter or Levant differentiator).

Filters x, y, theta of point a (``--method kf`` default, the thesis's choice, or ``levant``),
and publishes for every pose the filtered a, theta, their rates, and point p and p-dot
(eq. 3.1-3.2, offset ``--h``), carrying the pose's ``seq`` and ``t_capture``. Through lost or
held frames it coasts (predicts only) for ``--coast-ms``; after that its estimates carry
``stale: true`` until a real measurement restarts the filter.
"""

from __future__ import annotations

import logging
import sys

from components import bus
from components.estimator.config import EstimatorConfig
from components.estimator.logic import EstimatorLogic, PoseError
from components.runtime import Context, Reactive
from components.settings import Shell
from components.shell import entry_points

log = logging.getLogger("ddr.estimator")


class Estimator(Reactive, name="estimator", logic=EstimatorLogic):
    """The estimator's steps: each pose -> one estimate, in arrival order."""

    def on_start(self, ctx: Context) -> None:
        self.pub = ctx.publisher(bus.ESTIMATE)
        self._was_stale = True
        ctx.add_status(lambda: {"stale": self.logic.stale})
        c = self.config
        log.info("estimator: method %s, h %g m, coast %g ms", c.method, c.h, c.coast_ms)
        ctx.subscribe(bus.POSE, self.on_pose)

    def on_pose(self, msg: dict) -> None:
        try:
            body, event = self.logic.on_pose(msg)
        except PoseError as exc:
            self.ctx.reject(exc.reason, str(exc))
            return
        self.ctx.count(event)
        if event == "stale" and not self._was_stale:
            log.warning(
                "estimator: no measurement for more than %g ms: estimates are stale",
                self.config.coast_ms,
            )
        elif event == "restarted":
            log.info("estimator: measurement (seq %d): filter (re)started", msg["seq"])
        self._was_stale = event in ("stale", "no_fix")
        if body is not None:
            self.send(self.pub, body)


SHELL = Shell("ddr-estimator", __doc__.splitlines()[0], EstimatorConfig, Estimator.name)
build, main = entry_points(SHELL, Estimator)


if __name__ == "__main__":
    sys.exit(main())
