"""The base class of the fsp_ros nodes (:class:`FspNode`).

- Parameters declared from :class:`~fsp_ros.nodes.parameters.ParameterSpec` with descriptors (meaning
  and unit, ranges, read-only). A run-time change is validated as a whole set in the on-set
  callback (each spec, then the node's ``build_config`` on the merged values) and applied in the
  post-set callback, as rclpy's demos do; a rejected change keeps the old values and says why.
- Rejected input messages: counted per category, a throttled warning with the reason.
- A ``diagnostic_msgs/DiagnosticStatus`` of the node on ``/diagnostics`` every
  ``diagnostics_period`` seconds (plus whatever statuses the node adds).
- Outputs: :meth:`FspNode.publish_checked` publishes only messages whose every number is finite;
  one that is not is withheld, counted, logged and makes the status ERROR from then on.
- Time: ages of inputs come from :meth:`FspNode.age`; a clock that jumps back (``/clock`` under
  ``use_sim_time``) or changes its source makes every earlier input stale, as does a negative age.
- Text: every echoed string is bounded (:data:`MAX_TEXT`).

The process around the nodes (``--help``, start-up errors, spinning) is :mod:`fsp_ros.nodes.runner`.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections import Counter
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.clock import JumpThreshold, TimeJump
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from rclpy.qos import QoSProfile
from rclpy.subscription import Subscription

from fsp_ros.core.errors import ConfigError
from fsp_ros.core.monitor import Level
from fsp_ros.core.realtime import MAX_CPU_LATENCY, MAX_FIFO_PRIORITY, RealtimeRequest
from fsp_ros.nodes import status_keys
from fsp_ros.nodes.messages import Rejected, bounded, non_finite_field
from fsp_ros.nodes.parameters import (
    INFINITY_NOTE,
    NUMERIC_TEXT_NOTE,
    ParameterSpec,
    accepts_numeric_text,
    change_problem,
    coerced_value,
    first_problem,
)

Config = TypeVar("Config")

#: Choices of the ``executor`` parameter.
EXECUTORS = ("events", "single_threaded")


def realtime_specs(priority: int = 0, cpu: int = -1, cpu_latency: int = -1) -> tuple[ParameterSpec, ...]:
    """The ``realtime.*`` parameters (every node has them, in :data:`COMMON_SPECS`) with the given
    defaults: a node whose own specs include them (see :func:`node_specs`) starts with its own."""
    return (
        ParameterSpec(
            "realtime.priority", priority,
            "SCHED_FIFO priority (1-99) of the thread that spins this process's executor, set before it "
            "spins, with the process's memory locked where allowed; 0: normal scheduling. In a process of "
            "several nodes the first node's value counts",
            read_only=True, bounds=(0, MAX_FIFO_PRIORITY),
        ),
        ParameterSpec(
            "realtime.cpu", cpu,
            "CPU the spinning thread is pinned to; -1: any. In a process of several nodes the first node's "
            "value counts",
            read_only=True, bounds=(-1, 4095),
        ),
        ParameterSpec(
            "realtime.cpu_latency", cpu_latency,
            "longest wake-up latency every CPU may have while this process runs (µs; the kernel's CPU "
            "latency QoS, /dev/cpu_dma_latency, root only by default): 0 keeps idle CPUs polling, so a "
            "timer never waits for a CPU to wake, at the cost of idle CPUs staying busy (on a virtual "
            "machine, its host's); -1: as the kernel decides. Machine-wide, released when the process exits",
            read_only=True, bounds=(-1, MAX_CPU_LATENCY),
        ),
    )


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
    *realtime_specs(),
    ParameterSpec(
        "warn_throttle", 1.0,
        "shortest interval between two warnings of the same kind in the log (s); 0 logs all",
        bounds=(0.0, 3600.0),
    ),
)


def node_specs(specs: Sequence[ParameterSpec]) -> list[ParameterSpec]:
    """Every parameter of a node: its own ``specs``, then :data:`COMMON_SPECS` it does not declare
    itself (a node's own spec of a common name gives that node its default)."""
    own = {spec.name for spec in specs}
    return [*specs, *(spec for spec in COMMON_SPECS if spec.name not in own)]


#: ``hardware_id`` of every status the nodes publish.
HARDWARE_ID = "fsp"
#: Most messages of one topic handled in one callback: the one the executor hands over and those
#: already queued behind it (see :meth:`FspNode.take_waiting`).
MAX_BATCH = 64
#: Longest text the nodes copy into a log line, a rejection reason or a status value (characters).
MAX_TEXT = 300
#: Topics every rclpy node has; not listed in the ready line.
_INFRASTRUCTURE_TOPICS = ("/rosout", "/parameter_events")


@dataclass(frozen=True)
class Reception:
    """When an input arrived: node clock (s) and the clock epoch (jumps seen before it)."""

    seconds: float
    epoch: int


def descriptor(spec: ParameterSpec) -> ParameterDescriptor:
    """The ROS parameter descriptor of a spec (description, range, read-only, choices)."""
    result = ParameterDescriptor(name=spec.name, description=spec.description, read_only=spec.read_only)
    if spec.choices is not None:
        result.additional_constraints = f"one of: {', '.join(spec.choices)}"
    elif accepts_numeric_text(spec):
        result.additional_constraints = NUMERIC_TEXT_NOTE + (f"; {INFINITY_NOTE}" if spec.infinite else "")
    if spec.bounds is not None:
        low, high = spec.bounds
        if isinstance(spec.default, int) and not isinstance(spec.default, bool):
            result.integer_range = [IntegerRange(from_value=int(low), to_value=int(min(high, 2**62)), step=1)]
        else:
            result.floating_point_range = [FloatingPointRange(from_value=low, to_value=high, step=0.0)]
    return result


def key_values(values: dict[str, Any]) -> list[KeyValue]:
    """``KeyValue`` list of a dict; floats printed with 6 significant digits, text bounded."""
    return [
        KeyValue(
            key=bounded(key, MAX_TEXT),
            value=f"{value:.6g}" if isinstance(value, float) else bounded(str(value), MAX_TEXT),
        )
        for key, value in values.items()
    ]


class FspNode(Node, Generic[Config]):
    """A node with validated parameters, counted rejections and its own diagnostics status."""

    #: Whether :func:`run` announces the node ready once it is built (fk_node waits for its network).
    ready_when_built = True

    def __init__(self, name: str, specs: Sequence[ParameterSpec], parameter_files: Sequence[str] = (),
                 **kwargs: Any) -> None:
        super().__init__(name, **kwargs)
        #: The ``--params-file`` files of the process, for the ready line.
        self.parameter_files = tuple(parameter_files)
        self._specs = {spec.name: spec for spec in node_specs(specs)}
        self._coerce_overrides()
        for spec in self._specs.values():
            self.declare_parameter(spec.name, spec.default, descriptor(spec))
        values = self.parameter_values()
        problem = first_problem(list(self._specs.values()), values)
        if problem:
            raise ConfigError(problem)
        self.config: Config = self.build_config(values)
        self.add_pre_set_parameters_callback(self._coerce_numeric_text)
        #: Called with each configuration that a run-time change made current (after apply_config).
        self.config_listeners: list[Callable[[Config], None]] = []
        #: Each adjusts (level, message, values) of the node's own status before it is published.
        self.status_filters: list[Callable[[Level, str, dict[str, Any]], tuple[Level, str, dict[str, Any]]]] = []
        self._validated: Config | None = None  # the configuration of a change that passed on-set, to apply in post-set
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._post_set_parameters)
        self.fatal_error: str | None = None
        self.rejections: Counter[str] = Counter()
        self.last_rejection = ""
        self._reported_rejections = 0
        self._last_warned: dict[str, float] = {}
        self._suppressed: Counter[str] = Counter()
        self.withheld = 0  # outputs not published because a value was not finite
        self.last_withheld = ""
        #: What :func:`~fsp_ros.nodes.runner.run` set for the thread spinning this node (one line), or None.
        self.realtime_summary: str | None = None
        self.clock_epoch = 0  # backward jumps and time-source changes of the node clock so far
        self._jump_handle = self.get_clock().create_jump_callback(
            JumpThreshold(min_forward=None, min_backward=Duration(nanoseconds=-1), on_clock_change=True),
            post_callback=self._on_clock_jump,
        )
        self._sampler: Node | None = None  # the helper node of create_sampled_subscription(), made on first use
        self._diagnostics = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_timer(float(values["diagnostics_period"]), self.publish_diagnostics)

    # -- parameters -------------------------------------------------------------------------------
    def realtime_request(self) -> RealtimeRequest:
        """The real-time scheduling this node's ``realtime.*`` parameters ask for."""
        return RealtimeRequest(int(self.get_parameter("realtime.priority").value),
                               int(self.get_parameter("realtime.cpu").value),
                               int(self.get_parameter("realtime.cpu_latency").value))

    def parameter_values(self) -> dict[str, Any]:
        """Current value of every declared parameter (flat dotted names)."""
        return {name: _plain(self.get_parameter(name).value) for name in self._specs}

    def build_config(self, values: dict[str, Any]) -> Config:
        """The node's working configuration from a complete parameter set; raises ConfigError."""
        raise NotImplementedError

    def apply_config(self, config: Config) -> None:
        """Switch to a configuration that passed validation."""
        self.config = config

    def _coerce_overrides(self) -> None:
        """Numeric text given at start-up for a double parameter (``-p`` or a file) becomes the double,
        a boolean for a choice parameter the choice YAML read as it (``off``)."""
        overrides = self._parameter_overrides  # rclpy's own: the values rcl parsed for this node
        for name, parameter in list(overrides.items()):
            spec = self._specs.get(name)
            if spec is not None:
                value = coerced_value(spec, parameter.value)
                if value is not None:
                    overrides[name] = Parameter(name, value=value)

    def _coerce_numeric_text(self, parameters: list[Parameter]) -> list[Parameter]:
        """Before rclpy checks types: numeric text for a double parameter becomes the double (the text
        ``ros2 param load`` sends for a double written with an exponent, ros2/rclpy issue 1672), a
        boolean for a choice parameter the choice YAML read as it (``ros2 param set ... off``)."""
        result = []
        for parameter in parameters:
            spec = self._specs.get(parameter.name)
            value = None if spec is None else coerced_value(spec, parameter.value)
            result.append(parameter if value is None else Parameter(parameter.name, value=value))
        return result

    def _on_set_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        """Validate a change as a whole set: each value against its spec, then the configuration of the
        merged values (:meth:`build_config`); applied in :meth:`_post_set_parameters`."""
        changes = {parameter.name: _plain(parameter.value) for parameter in parameters}
        names = bounded(", ".join(sorted(changes)), MAX_TEXT)
        self._validated = None
        problem = change_problem(self._specs, changes)
        if problem is None:
            try:
                self._validated = self.build_config({**self.parameter_values(), **changes})
            except ConfigError as error:
                problem = str(error)
        if problem is None:
            return SetParametersResult(successful=True)
        reason = bounded(problem, MAX_TEXT)
        self.get_logger().warning(f"parameter change rejected ({names}): {reason}")
        return SetParametersResult(successful=False, reason=reason)

    def _post_set_parameters(self, parameters: list[Parameter]) -> None:
        """Apply the configuration the on-set callback validated for these parameters."""
        config, self._validated = self._validated, None
        if config is None:
            return
        self.apply_config(config)
        for listener in self.config_listeners:
            listener(config)
        self.get_logger().info(f"parameters changed: {bounded(', '.join(sorted(p.name for p in parameters)), MAX_TEXT)}")

    def fail(self, reason: str) -> None:
        """Stop the node from any thread: log ``reason``, publish an ERROR status with it; :func:`run`
        then exits with code 2."""
        self.fatal_error = bounded(reason, MAX_TEXT)
        self.get_logger().error(self.fatal_error)
        with contextlib.suppress(Exception):  # the context may be going already; the exit code still tells
            self.publish_diagnostics()
        self.context.try_shutdown()

    # -- ready line -------------------------------------------------------------------------------
    def announce_ready(self, detail: str = "") -> None:
        """Log the one ready line: ``detail``, the topics served and the parameters files used."""
        def topics(endpoints: Iterable[Any]) -> str:
            names = sorted({e.topic_name for e in endpoints if e.topic_name not in _INFRASTRUCTURE_TOPICS})
            return ", ".join(names) or "nothing"

        files = ", ".join(self.parameter_files) or "none (declared defaults and overrides)"
        prefix = f"ready: {detail}; " if detail else "ready: "
        subscribed = [*self.subscriptions, *(self._sampler.subscriptions if self._sampler is not None else ())]
        self.get_logger().info(
            f"{prefix}subscribes {topics(subscribed)}; publishes {topics(self.publishers)}; "
            f"parameters files: {files}"
        )

    # -- time -------------------------------------------------------------------------------------
    def _on_clock_jump(self, jump: TimeJump) -> None:
        self.clock_epoch += 1
        self.get_logger().warning(
            f"node clock jumped by {jump.delta.nanoseconds * 1e-9:.6g} s"
            + (" (time source changed)" if jump.clock_change != 0 else "")
            + ": every input received before is stale"
        )

    def received_now(self) -> Reception:
        """A reception mark for an input arriving now (for :meth:`age`)."""
        return Reception(self.seconds_now(), self.clock_epoch)

    def age(self, received: Reception | None) -> float | None:
        """Seconds since ``received`` (node clock); None if nothing was received; ``inf`` (stale) if the
        clock jumped back or changed source since, or the age would be negative."""
        if received is None:
            return None
        age = self.seconds_now() - received.seconds
        return age if received.epoch == self.clock_epoch and age >= 0.0 else math.inf

    # -- output -----------------------------------------------------------------------------------
    def publish_checked(self, *outputs: tuple[Publisher, Any]) -> bool:
        """Publish every ``(publisher, message)`` pair, or none if any number in them is not finite.

        The last line of defence: a withheld output is counted, logged (throttled) as an error, and
        the status is ERROR from then on. Returns whether the messages were published.
        """
        for publisher, message in outputs:
            field = non_finite_field(message)
            if field is not None:
                self.withheld += 1
                self.last_withheld = f"{publisher.topic_name}: {field} is not finite"
                self.warn_throttled("output/non_finite", f"output withheld: {self.last_withheld}", error=True)
                return False
        for publisher, message in outputs:
            publisher.publish(message)
        return True

    # -- input ------------------------------------------------------------------------------------
    def create_sampled_subscription(self, message_type: type, topic: str, qos: QoSProfile) -> Subscription:
        """A subscription that no callback serves: the newest ``qos.depth`` messages wait in its queue
        (older ones are dropped there, never converted) until :meth:`take_waiting` takes them, on a
        timer of this node at the rate it needs.

        It belongs to a hidden helper node that no executor spins, so a message costs its delivery
        and nothing more. The topic is resolved (namespace, remapping) by this node.
        """
        if self._sampler is None:
            self._sampler = Node(
                f"_{self.get_name()}_sampled", namespace=self.get_namespace(), context=self.context,
                use_global_arguments=False, enable_rosout=False, start_parameter_services=False,
            )
        return self._sampler.create_subscription(
            message_type, self.resolve_topic_name(topic), lambda _: None, qos
        )

    def destroy_node(self) -> None:
        """Destroy the helper node of the sampled subscriptions with this one."""
        if self._sampler is not None:
            self._sampler.destroy_node()
            self._sampler = None
        super().destroy_node()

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
        reason = bounded(rejected.reason, MAX_TEXT)
        self.last_rejection = f"{topic}: {reason}"
        self.warn_throttled(f"{topic}/{rejected.category}", f"ignored {topic} message: {reason}")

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
        if self.withheld:
            level = Level.ERROR
            message = f"{self.withheld} output(s) withheld: a value was not finite (last {self.last_withheld})"
        if self.fatal_error:
            level, message = Level.ERROR, f"stopping: {self.fatal_error}"
        if self.realtime_summary is not None:
            values = {**values, status_keys.REALTIME_SCHEDULING: self.realtime_summary}
        values = {**values, status_keys.REJECTED_TOTAL: total, status_keys.OUTPUTS_WITHHELD_TOTAL: self.withheld}
        values.update({status_keys.rejected(category): count for category, count in sorted(self.rejections.items())})
        if self.last_rejection:
            values[status_keys.LAST_REJECTION] = self.last_rejection
        status = DiagnosticStatus(
            level=bytes([int(level)]),
            name=self.get_fully_qualified_name(),
            message=bounded(message, MAX_TEXT),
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


