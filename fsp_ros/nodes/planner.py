"""Planning and checking moves on a thread of their own, so that the control tick never waits for them.

ik_node hands each valid target to :class:`BackgroundPlanner` (:meth:`~BackgroundPlanner.submit`) as a
:class:`MoveRequest`; the planner's thread plans and checks the newest one with one of the
controller's ``plan_*`` methods (which only read the controller) and leaves the outcome for the tick
to commit (:meth:`~BackgroundPlanner.take`). A target replaced by a newer one
before it was planned, or a plan replaced before the tick took it, is counted as coalesced. After
each plan the thread pauses ``1/share - 1`` planning times, so planning takes at most ``share`` of
a core however fast targets arrive. The planning lead is that of the last request of the same kind
(its ``origin`` when that is a topic's name): a trajectory, planned in tens of milliseconds, gets its
own lead and not the few milliseconds of the twists before it.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from fsp_ros.core.controller import PlannedMove
from fsp_ros.core.motion import PathRefusal

#: A move starts this many times the last planning time after its target was taken (within the
#: bounds below, s), so that the setpoint switches to it seamlessly once the tick commits it.
PLANNING_LEAD_FACTOR = 2.0
MIN_PLANNING_LEAD = 0.005
MAX_PLANNING_LEAD = 0.25
#: Longest wait (s) of the planner's thread before it checks that it should go on.
WAKE_PERIOD = 0.1


@dataclass(frozen=True)
class MoveRequest:
    """A move to plan: ``plan(now, lead)`` gives it starting ``lead`` s after ``now`` (s), or why not;
    ``origin`` says who asked (an action goal; None for a topic)."""

    plan: Callable[[float, float], PlannedMove | PathRefusal]
    origin: object = None


class BackgroundPlanner:
    """The newest request, planned on a background thread; the outcome waits for the tick."""

    def __init__(self, clock: Callable[[], float], share: float) -> None:
        self.clock = clock  # the node clock, s
        self.share = share  # largest share of a core spent planning
        self.planning_time = 0.02  # s, how long the last plan took
        self._planning_times: dict[str | None, float] = {}  # s, the last plan of each kind of request
        self.coalesced = 0
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._waiting: MoveRequest | None = None
        self._outcome: tuple[MoveRequest, PlannedMove | PathRefusal] | None = None
        self.thread = threading.Thread(target=self._run, name="ik_planner", daemon=True)
        self.thread.start()

    def submit(self, request: MoveRequest) -> MoveRequest | None:
        """Plan ``request`` next; a request still waiting is replaced (coalesced) and returned."""
        with self._lock:
            replaced, self._waiting = self._waiting, request
            if replaced is not None:
                self.coalesced += 1
        self._wake.set()
        return replaced

    def coalesce(self, count: int) -> None:
        """Count ``count`` requests superseded before they were handed over (older ones of a batch)."""
        with self._lock:
            self.coalesced += count

    def retry(self, request: MoveRequest) -> MoveRequest | None:
        """Plan ``request`` again (its plan started from a move that is no longer current), unless a
        newer one waits: then ``request`` is coalesced into it (counted) and returned."""
        with self._lock:
            if self._waiting is not None:
                self.coalesced += 1
                return request
            self._waiting = request
        self._wake.set()
        return None

    def discard(self) -> MoveRequest | None:
        """Forget the request waiting (halt, stop): it is returned, not counted as coalesced."""
        with self._lock:
            waiting, self._waiting = self._waiting, None
        return waiting

    def take(self) -> tuple[MoveRequest, PlannedMove | PathRefusal] | None:
        """The newest outcome not taken yet: the request and its planned move, or why it is refused."""
        with self._lock:
            outcome, self._outcome = self._outcome, None
        return outcome

    def stop(self) -> None:
        """End the thread (after the plan in progress)."""
        self._stop.set()
        self._wake.set()
        self.thread.join(timeout=10.0)

    def _run(self) -> None:
        while not self._stop.is_set():
            self._wake.wait(WAKE_PERIOD)
            self._wake.clear()
            with self._lock:
                request, self._waiting = self._waiting, None
            if request is None:
                continue
            began = time.monotonic()
            kind = request.origin if isinstance(request.origin, str) else None
            expected = self._planning_times.get(kind, self.planning_time)
            lead = min(max(PLANNING_LEAD_FACTOR * expected, MIN_PLANNING_LEAD), MAX_PLANNING_LEAD)
            outcome = request.plan(self.clock(), lead)
            self.planning_time = self._planning_times[kind] = time.monotonic() - began
            with self._lock:
                if self._outcome is not None:
                    self.coalesced += 1
                self._outcome = (request, outcome)
            self._stop.wait(self.planning_time * (1.0 / self.share - 1.0))
