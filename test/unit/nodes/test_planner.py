"""ik_node's background planner: every request is planned or coalesced into a newer one, and counted."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

from fsp_ros.nodes.planner import BackgroundPlanner, MoveRequest

WAIT = 10.0  # s, generous: the planner's thread may be slow to run on a loaded machine


def _wait_for(condition: Callable[[], bool]) -> bool:
    deadline = time.monotonic() + WAIT
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.001)
    return True


class Plan:
    """A plan that says it started, then waits for ``release`` before it returns its name."""

    def __init__(self, name: str, release: threading.Event | None = None) -> None:
        self.name = name
        self.started = threading.Event()
        self.release = release

    def __call__(self, now: float, lead: float) -> object:
        self.started.set()
        if self.release is not None:
            assert self.release.wait(WAIT)
        return self.name


def _take(planner: BackgroundPlanner) -> tuple[MoveRequest, object]:
    """The planner's next outcome (waits for it)."""
    outcomes: list[tuple[MoveRequest, object]] = []

    def taken() -> bool:
        outcome = planner.take()
        if outcome is not None:
            outcomes.append(outcome)
        return bool(outcomes)

    assert _wait_for(taken)
    return outcomes[0]


def test_a_request_retried_behind_a_newer_one_is_coalesced_and_returned() -> None:
    planner = BackgroundPlanner(time.monotonic, share=1.0)
    try:
        release = threading.Event()
        first = Plan("first", release)
        assert planner.submit(MoveRequest(first)) is None
        assert first.started.wait(WAIT)  # the thread plans it; the next one waits
        release_newer = threading.Event()  # its outcome must not replace the first's before that is taken
        newer = MoveRequest(Plan("newer", release_newer))
        assert planner.submit(newer) is None
        stale = MoveRequest(Plan("stale"), origin="goal")
        assert planner.retry(stale) is stale  # a newer one waits: the retried one goes, counted
        assert planner.coalesced == 1
        release.set()
        assert _take(planner)[1] == "first"
        release_newer.set()
        request, outcome = _take(planner)
        assert (request, outcome) == (newer, "newer")
        assert planner.coalesced == 1
    finally:
        planner.stop()


def test_a_request_retried_with_nothing_waiting_is_planned_again() -> None:
    planner = BackgroundPlanner(time.monotonic, share=1.0)
    try:
        again = MoveRequest(Plan("again"))
        assert planner.retry(again) is None
        assert _take(planner) == (again, "again")
        assert planner.coalesced == 0
    finally:
        planner.stop()


def test_every_submitted_request_is_planned_or_coalesced() -> None:
    planner = BackgroundPlanner(time.monotonic, share=1.0)
    planned = 0
    try:
        submitted = 500
        for index in range(submitted):
            planner.submit(MoveRequest(Plan(str(index))))
            if planner.take() is not None:
                planned += 1
        last = MoveRequest(Plan("last"))
        planner.submit(last)
        while True:
            request, _ = _take(planner)
            planned += 1
            if request is last:
                break
        assert planned + planner.coalesced == submitted + 1, (planned, planner.coalesced)
    finally:
        planner.stop()
