"""Plumbing shared by the fsp_ros nodes.

- Parameters declared from :class:`~fsp_ros.nodes.parameters.ParameterSpec` with descriptors (meaning
  and unit, ranges, read-only); run-time changes validated as a whole set by the node's
  ``build_config`` and rejected with a reason (the old values stay).
- Rejected input messages: counted per category, a throttled warning with the reason.
- A ``diagnostic_msgs/DiagnosticStatus`` of the node on ``/diagnostics`` every
  ``diagnostics_period`` seconds (plus whatever statuses the node adds).
- :func:`run`: the body of every node's ``main()``; :func:`spin` with the executor the
  ``executor`` parameter names.
"""

from __future__ import annotations

import math
import signal
import sys
import threading
import time
from collections import Counter
from collections.abc import Callable, Sequence
from typing import Any, Generic, TypeVar

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.exceptions import InvalidParameterTypeException, ParameterException
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from rclpy.subscription import Subscription

from fsp_ros.core.errors import ConfigError, FspError
from fsp_ros.core.monitor import Level
from fsp_ros.nodes.messages import Rejected
from fsp_ros.nodes.parameters import Accepted, ParameterSpec, first_problem, validate_changes

Config = TypeVar("Config")

#: Choices of the ``executor`` parameter.
EXECUTORS = ("events", "single_threaded")
#: Longest wait of one spin (s); the loop then checks that it should go on.
SPIN_PERIOD = 0.1

#: Parameters every node has.
COMMON_SPECS = (
    ParameterSpec(
        "diagnostics_period", 1.0, "period of this node's status on /diagnostics (s)",
        read_only=True, bounds=(0.01, 60.0),
    ),
    ParameterSpec(
        "executor", "events",
        "how the node is spun when run as a process: events (rclpy's events executor, the "
        "cheaper per message) or single_threaded (rclpy's SingleThreadedExecutor)",
        read_only=True, choices=EXECUTORS,
    ),
    ParameterSpec(
        "warn_throttle", 1.0,
        "shortest interval between two warnings of the same kind in the log (s); 0 logs all",
        bounds=(0.0, 3600.0),
    ),
)
#: ``hardware_id`` of every status the nodes publish.
HARDWARE_ID = "fsp"
#: Most messages of one topic handled in one callback: the one the executor hands over and those
#: already queued behind it (see :meth:`FspNode.take_waiting`).
MAX_BATCH = 64
#: Exit code of a node that could not start (bad parameters).
START_FAILURE = 2


def descriptor(spec: ParameterSpec) -> ParameterDescriptor:
    """The ROS parameter descriptor of a spec (description, range, read-only, choices)."""
    result = ParameterDescriptor(name=spec.name, description=spec.description, read_only=spec.read_only)
    if spec.choices is not None:
        result.additional_constraints = f"one of: {', '.join(spec.choices)}"
    if spec.bounds is not None:
        low, high = spec.bounds
        if isinstance(spec.default, int) and not isinstance(spec.default, bool):
            result.integer_range = [IntegerRange(from_value=int(low), to_value=int(min(high, 2**62)), step=1)]
        else:
            result.floating_point_range = [FloatingPointRange(from_value=low, to_value=high, step=0.0)]
    return result


def key_values(values: dict[str, Any]) -> list[KeyValue]:
    """``KeyValue`` list of a dict; floats printed with 6 significant digits."""
    return [
        KeyValue(key=key, value=f"{value:.6g}" if isinstance(value, float) else str(value))
        for key, value in values.items()
    ]


class FspNode(Node, Generic[Config]):
    """A node with validated parameters, counted rejections and its own diagnostics status."""

    def __init__(self, name: str, specs: Sequence[ParameterSpec], **kwargs: Any) -> None:
        super().__init__(name, **kwargs)
        self._specs = {spec.name: spec for spec in (*specs, *COMMON_SPECS)}
        for spec in self._specs.values():
            self.declare_parameter(spec.name, spec.default, descriptor(spec))
        values = self.parameter_values()
        problem = first_problem(list(self._specs.values()), values)
        if problem:
            raise ConfigError(problem)
        self.config: Config = self.build_config(values)
        #: Called with each configuration that a run-time change made current (after apply_config).
        self.config_listeners: list[Callable[[Config], None]] = []
        #: Each adjusts (level, message, values) of the node's own status before it is published.
        self.status_filters: list[Callable[[Level, str, dict[str, Any]], tuple[Level, str, dict[str, Any]]]] = []
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.fatal_error: str | None = None
        self.rejections: Counter[str] = Counter()
        self.last_rejection = ""
        self._reported_rejections = 0
        self._last_warned: dict[str, float] = {}
        self._suppressed: Counter[str] = Counter()
        self._diagnostics = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_timer(float(values["diagnostics_period"]), self.publish_diagnostics)

    # -- parameters -------------------------------------------------------------------------------
    def parameter_values(self) -> dict[str, Any]:
        """Current value of every declared parameter (flat dotted names)."""
        return {name: _plain(self.get_parameter(name).value) for name in self._specs}

    def build_config(self, values: dict[str, Any]) -> Config:
        """The node's working configuration from a complete parameter set; raises ConfigError."""
        raise NotImplementedError

    def apply_config(self, config: Config) -> None:
        """Switch to a configuration that passed validation."""
        self.config = config

    def _on_set_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        changes = {parameter.name: _plain(parameter.value) for parameter in parameters}
        verdict = validate_changes(self._specs, self.parameter_values(), changes, self.build_config)
        if isinstance(verdict, Accepted):
            self.apply_config(verdict.config)
            for listener in self.config_listeners:
                listener(verdict.config)
            self.get_logger().info(f"parameters changed: {', '.join(sorted(changes))}")
            return SetParametersResult(successful=True)
        self.get_logger().warning(f"parameter change rejected ({', '.join(sorted(changes))}): {verdict}")
        return SetParametersResult(successful=False, reason=verdict)

    def fail(self, reason: str) -> None:
        """Stop the node from any thread: log ``reason``; :func:`run` then exits with code 2."""
        self.fatal_error = reason
        self.get_logger().error(reason)
        self.context.try_shutdown()

    # -- input ------------------------------------------------------------------------------------
    def take_waiting(self, subscription: Subscription, limit: int = MAX_BATCH - 1) -> list[Any]:
        """Up to ``limit`` messages already queued on ``subscription``, oldest first.

        Taken past the executor, so that a node that fell behind catches up in one batch instead
        of one callback per message.
        """
        taken: list[Any] = []
        handle = subscription.handle
        while len(taken) < limit:
            with handle:
                message_and_info = handle.take_message(subscription.msg_type, subscription.raw)
            if message_and_info is None:
                break
            taken.append(message_and_info[0])
        return taken

    # -- rejected input ---------------------------------------------------------------------------
    def reject(self, topic: str, rejected: Rejected) -> None:
        """Count a message that is not used and log a throttled warning with the reason."""
        self.rejections[rejected.category] += 1
        self.last_rejection = f"{topic}: {rejected.reason}"
        self.warn_throttled(f"{topic}/{rejected.category}", f"ignored {topic} message: {rejected.reason}")

    def warn_throttled(self, kind: str, text: str, error: bool = False) -> None:
        """Log ``text`` unless a warning of the same ``kind`` was logged within ``warn_throttle`` s."""
        now = time.monotonic()
        period = float(self.get_parameter("warn_throttle").value)
        last = self._last_warned.get(kind, -math.inf)
        if now - last < period:
            self._suppressed[kind] += 1
            return
        suppressed = self._suppressed.pop(kind, 0)
        suffix = f" ({suppressed} more like it since the last report)" if suppressed else ""
        self._last_warned[kind] = now
        # One call site per severity: rclpy refuses a call site whose severity changes.
        if error:
            self.get_logger().error(text + suffix)
        else:
            self.get_logger().warning(text + suffix)

    # -- diagnostics ------------------------------------------------------------------------------
    def node_status(self) -> tuple[Level, str, dict[str, Any]]:
        """Level, message and values of this node's own status (override to add to it)."""
        return Level.OK, "running", {}

    def extra_statuses(self) -> list[DiagnosticStatus]:
        """Further statuses published with the node's own (the monitor's per-leg statuses)."""
        return []

    def publish_diagnostics(self) -> None:
        """Publish this node's status (and its extra statuses) on /diagnostics."""
        level, message, values = self.node_status()
        for adjust in self.status_filters:
            level, message, values = adjust(level, message, values)
        total = sum(self.rejections.values())
        fresh = total - self._reported_rejections
        self._reported_rejections = total
        if fresh and level == Level.OK:
            level, message = Level.WARN, f"{fresh} message(s) rejected since the last report"
        values = {**values, "rejected (total)": total}
        values.update({f"rejected: {category}": count for category, count in sorted(self.rejections.items())})
        if self.last_rejection:
            values["last rejection"] = self.last_rejection
        status = DiagnosticStatus(
            level=bytes([int(level)]),
            name=self.get_fully_qualified_name(),
            message=message,
            hardware_id=HARDWARE_ID,
            values=key_values(values),
        )
        array = DiagnosticArray(status=[status, *self.extra_statuses()])
        array.header.stamp = self.get_clock().now().to_msg()
        self._diagnostics.publish(array)

    def seconds_now(self) -> float:
        """The node clock (ROS time: follows /clock under use_sim_time) in seconds."""
        return self.get_clock().now().nanoseconds * 1e-9


def _plain(value: Any) -> Any:
    """Parameter values as plain Python types (arrays as lists)."""
    if isinstance(value, (str, bytes, bool, int, float)) or value is None:
        return value
    return list(value)


def spin(node: Node, executor: str = "events", stop: threading.Event | None = None) -> None:
    """Spin ``node`` with one of :data:`EXECUTORS` until its context shuts down or ``stop`` is set.

    Every wait is bounded by :data:`SPIN_PERIOD`, so the loop sees ``stop`` (set by a signal
    handler) within that time; an unbounded ``spin_once()`` of the events executor never returned
    in a node process here, not even on SIGINT.
    """
    spinner: Executor
    spinner = EventsExecutor(context=node.context) if executor == "events" else SingleThreadedExecutor(context=node.context)
    spinner.add_node(node)
    try:
        while node.context.ok() and not (stop is not None and stop.is_set()):
            spinner.spin_once(timeout_sec=SPIN_PERIOD)
    except ExternalShutdownException:
        pass  # the context was shut down while waiting
    finally:
        spinner.remove_node(node)


def run(factory: Callable[[], Node], args: Sequence[str] | None = None) -> int:
    """Create the node, spin until SIGINT / SIGTERM / external shutdown, clean up; the exit code.

    SIGINT and SIGTERM only ask the spin loop to stop (rclpy's own handlers are not installed):
    the node is then destroyed and the context shut down from the main thread, never from a
    signal while a callback runs.
    """
    # Every output is checked for finiteness and refused with a reason; numpy's own warnings about
    # overflow in garbage input would only add noise to the log.
    np.seterr(all="ignore")
    stop = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())
    rclpy.init(args=None if args is None else list(args), signal_handler_options=SignalHandlerOptions.NO)
    node: Node | None = None
    try:
        node = factory()
        executor = node.get_parameter("executor").value if node.has_parameter("executor") else EXECUTORS[0]
        spin(node, executor, stop)
    except RuntimeError:
        # fail() shuts the context down from the network thread; a wait or a publish in flight
        # then fails with RCLError. The node stops with its fatal error, below.
        if rclpy.ok():
            raise
    except InvalidParameterTypeException as error:
        print(f"error: {error} (a double needs a decimal point in YAML and on -p: 50.0, not 50)", file=sys.stderr)
        return START_FAILURE
    except (FspError, ParameterException) as error:
        print(f"error: {error}", file=sys.stderr)
        return START_FAILURE
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    failure = getattr(node, "fatal_error", None)
    if failure:
        print(f"error: {failure}", file=sys.stderr)
        return START_FAILURE
    return 0
