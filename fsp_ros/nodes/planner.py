"""Planning and checking moves on a thread of their own, so that the control tick never waits for them.

ik_node hands each valid target to :class:`BackgroundPlanner` (:meth:`~BackgroundPlanner.submit`);
the planner's thread plans and checks the newest one with
:meth:`fsp_ros.core.controller.Controller.plan_move` (which only reads the controller) and leaves the
outcome for the tick to commit (:meth:`~BackgroundPlanner.take`). A target replaced by a newer one
before it was planned, or a plan replaced before the tick took it, is counted as coalesced. After
each plan the thread pauses ``1/share - 1`` planning times, so planning takes at most ``share`` of
a core however fast targets arrive.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

from fsp_ros.core.controller import Controller, PlannedMove
from fsp_ros.core.motion import PathRefusal
from fsp_ros.nodes.messages import Pose

#: A move starts this many times the last planning time after its target was taken (within the
#: bounds below, s), so that the setpoint switches to it seamlessly once the tick commits it.
PLANNING_LEAD_FACTOR = 2.0
MIN_PLANNING_LEAD = 0.005
MAX_PLANNING_LEAD = 0.25
#: Longest wait (s) of the planner's thread before it checks that it should go on.
WAKE_PERIOD = 0.1


class BackgroundPlanner:
    """The newest target, planned on a background thread; the outcome waits for the tick."""

    def __init__(self, controller: Controller, clock: Callable[[], float], share: float) -> None:
        self.controller = controller
        self.clock = clock  # the node clock, s
        self.share = share  # largest share of a core spent planning
        self.planning_time = 0.02  # s, how long the last plan took
        self.coalesced = 0
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._waiting: Pose | None = None
        self._outcome: tuple[Pose, PlannedMove | PathRefusal] | None = None
        self._thread = threading.Thread(target=self._run, name="ik_planner", daemon=True)
        self._thread.start()

    def submit(self, pose: Pose) -> None:
        """Plan ``pose`` next; a target still waiting is replaced (coalesced)."""
        with self._lock:
            if self._waiting is not None:
                self.coalesced += 1
            self._waiting = pose
        self._wake.set()

    def retry(self, pose: Pose) -> None:
        """Plan ``pose`` again (its plan started from a move that is no longer current), unless a newer
        target waits."""
        with self._lock:
            if self._waiting is None:
                self._waiting = pose
        self._wake.set()

    def take(self) -> tuple[Pose, PlannedMove | PathRefusal] | None:
        """The newest outcome not taken yet: the target and its planned move, or why it is refused."""
        with self._lock:
            outcome, self._outcome = self._outcome, None
        return outcome

    def stop(self) -> None:
        """End the thread (after the plan in progress)."""
        self._stop.set()
        self._wake.set()
        self._thread.join(timeout=10.0)

    def _run(self) -> None:
        while not self._stop.is_set():
            self._wake.wait(WAKE_PERIOD)
            self._wake.clear()
            with self._lock:
                pose, self._waiting = self._waiting, None
            if pose is None:
                continue
            began = time.monotonic()
            lead = min(max(PLANNING_LEAD_FACTOR * self.planning_time, MIN_PLANNING_LEAD), MAX_PLANNING_LEAD)
            outcome = self.controller.plan_move(pose.position, pose.rotation, self.clock(), lead)
            self.planning_time = time.monotonic() - began
            with self._lock:
                if self._outcome is not None:
                    self.coalesced += 1
                self._outcome = (pose, outcome)
            self._stop.wait(self.planning_time * (1.0 / self.share - 1.0))
