r"""The process around the fsp_ros nodes: the body of every executable's ``main()``.

:func:`run` handles ``--help``, checks the parameters files before rcl reads them, turns start-up
failures into one line and exit code 2, logs one ready line per node, and :func:`spin`\ s the nodes
with the executor their ``executor`` parameter names, on a thread given the real-time scheduling their
``realtime.*`` parameters ask for (:func:`schedule_realtime`); a background thread that fails stops them.
"""

from __future__ import annotations

import gc
import re
import signal
import sys
import threading
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

# numpy imports numpy.ma the first time np.unique (the path check) or np.percentile runs: ~30 ms with
# the interpreter lock held. Imported here, before any node spins, it cannot stall a control tick.
import numpy.ma
import rclpy
from rclpy.exceptions import InvalidParameterTypeException, ParameterException
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from fsp_ros.core.errors import ConfigError, FspError
from fsp_ros.core.platform import check_parameters_file
from fsp_ros.core.realtime import RealtimeOutcome, apply_realtime
from fsp_ros.nodes.messages import bounded
from fsp_ros.nodes.node import EXECUTORS, MAX_TEXT, FspNode, node_specs

#: Longest wait of one spin (s); the loop then checks that it should go on.
SPIN_PERIOD = 0.1
#: Exit code of a node that could not start (bad parameters), or that stopped on a fatal error.
START_FAILURE = 2


def spin(nodes: Node | Sequence[Node], executor: str = "events", stop: threading.Event | None = None) -> None:
    """Spin ``nodes`` (one, or several of one context) in one executor of :data:`EXECUTORS` until
    their context shuts down or ``stop`` is set.

    Every wait is bounded by :data:`SPIN_PERIOD`, so the loop sees ``stop`` (set by a signal
    handler) within that time; an unbounded ``spin_once()`` of the events executor never returned
    in a node process here, not even on SIGINT.
    """
    served = [nodes] if isinstance(nodes, Node) else list(nodes)
    context = served[0].context
    spinner: Executor
    spinner = EventsExecutor(context=context) if executor == "events" else SingleThreadedExecutor(context=context)
    for node in served:
        spinner.add_node(node)
    try:
        while context.ok() and not (stop is not None and stop.is_set()):
            spinner.spin_once(timeout_sec=SPIN_PERIOD)
    except ExternalShutdownException:
        pass  # the context was shut down while waiting
    finally:
        for node in served:
            spinner.remove_node(node)


#: A node class or a function that makes a node; an :class:`FspNode` class is given the process's
#: ``parameter_files``.
NodeFactory = Callable[..., Node]


def run(factories: NodeFactory | Sequence[NodeFactory], args: Sequence[str] | None = None) -> int:
    """Create the node (or the nodes, spun by one executor in this process), spin until SIGINT /
    SIGTERM / external shutdown, clean up; the exit code.

    ``--help`` (also after ``--ros-args``) prints the usage, topics and parameters and returns 0.
    Every ``--params-file`` is checked first (a regular UTF-8 file of bounded size, valid YAML
    without duplicate keys), so rcl never blocks on a FIFO or reads a device. Whatever stops the
    start-up (a bad file, a malformed ``-p``, an unwritable log directory, invalid parameters of
    any node) is one line on stderr and exit code 2; so is a fatal error of any node later, also
    one raised in a background thread. SIGINT and SIGTERM only ask the spin loop to stop (rclpy's
    own handlers are not installed): the nodes are then destroyed and the context shut down from
    the main thread. The first node's ``executor`` parameter chooses the executor.
    """
    factories = list(factories) if isinstance(factories, Sequence) else [factories]
    arguments = list(sys.argv[1:] if args is None else args)
    if "--help" in arguments or "-h" in arguments:
        print(usage(factories[0]))
        return 0
    # Every output is checked for finiteness and refused with a reason; numpy's own warnings about
    # overflow in garbage input would only add noise to the log.
    np.seterr(all="ignore")
    try:
        files = parameter_files(arguments)
        for path in files:
            check_parameters_file(path)
    except ConfigError as error:
        print(f"error: {bounded(str(error), MAX_TEXT)}", file=sys.stderr)
        return START_FAILURE
    stop = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())
    try:
        rclpy.init(args=None if args is None else list(args), signal_handler_options=SignalHandlerOptions.NO)
    except Exception as error:  # rcl's errors (RCLError and friends) share no base but Exception
        print(f"error: cannot start: {_first_line(error)}", file=sys.stderr)
        return START_FAILURE
    nodes: list[Node] = []
    previous_hook = threading.excepthook
    try:
        for factory in factories:
            problem = _create(factory, nodes, files)
            if problem is not None:
                print(f"error: {problem}", file=sys.stderr)
                return START_FAILURE
        threading.excepthook = _thread_failure_hook(nodes)
        for node in nodes:
            if getattr(node, "ready_when_built", False) and isinstance(node, FspNode):
                node.announce_ready()
        first = nodes[0]
        executor = first.get_parameter("executor").value if first.has_parameter("executor") else EXECUTORS[0]
        schedule_realtime(nodes)
        settle_memory()
        spin(nodes, executor, stop)
    except RuntimeError:
        # fail() shuts the context down from the network thread; a wait or a publish in flight
        # then fails with RCLError. The node stops with its fatal error, below.
        if rclpy.ok():
            raise
    finally:
        threading.excepthook = previous_hook
        for node in reversed(nodes):
            node.destroy_node()
        rclpy.try_shutdown()
    failures = [failure for node in nodes if (failure := getattr(node, "fatal_error", None))]
    for failure in failures:
        print(f"error: {failure}", file=sys.stderr)
    return START_FAILURE if failures else 0


def schedule_realtime(nodes: Sequence[Node]) -> RealtimeOutcome | None:
    """Apply the first node's ``realtime.*`` request to the calling thread (the one that will spin),
    and one priority below it to every other thread the process has by then (the nodes' own, rclpy's
    and the DDS threads that receive and send), the Python ones pinned to its CPU
    (:func:`~fsp_ros.core.realtime.apply_realtime`); threads started later inherit their starter's. One
    log line says what is in force (a warning if any part was refused), and each node's status
    carries it. None when the first node has no such parameters."""
    first = nodes[0]
    if not isinstance(first, FspNode):
        return None
    outcome = apply_realtime(first.realtime_request(), helpers=other_threads(), companions=python_threads())
    summary = bounded(outcome.summary(), MAX_TEXT)
    for node in nodes:
        if isinstance(node, FspNode):
            node.realtime_summary = summary
    if outcome.refusals:
        first.get_logger().warning(f"real-time scheduling not granted, the loop runs with what it has: {summary}")
    elif outcome.request.wanted:
        first.get_logger().info(f"real-time scheduling: {summary}")
    return outcome


def settle_memory() -> None:
    """Collect once, then exempt every object that exists now from the interpreter's collections: the
    nodes, the libraries and the model live as long as the process, and a full collection that scanned
    them all took 38 ms on the control thread. What the running nodes allocate is still collected."""
    gc.collect()
    gc.freeze()


def other_threads() -> list[int]:
    """Kernel thread ids of this process's threads besides the calling one (none where /proc is missing)."""
    try:
        threads = [int(entry.name) for entry in Path("/proc/self/task").iterdir()]
    except OSError:
        return []
    return [thread for thread in threads if thread != threading.get_native_id()]


def python_threads() -> list[int]:
    """Kernel thread ids of this process's Python threads besides the calling one (those that take the
    interpreter lock: a node's planner or action thread; not the DDS threads)."""
    here = threading.get_native_id()
    return [thread.native_id for thread in threading.enumerate() if thread.native_id not in (None, here)]


def _create(factory: NodeFactory, nodes: list[Node], parameter_files: Sequence[str]) -> str | None:
    """Build one node (told the process's parameters files) and append it to ``nodes``; the one-line
    reason it could not start, or None."""
    try:
        told = isinstance(factory, type) and issubclass(factory, FspNode)  # an FspNode names its files when ready
        nodes.append(factory(parameter_files=parameter_files) if told else factory())
    except InvalidParameterTypeException as error:
        return f"{bounded(str(error), MAX_TEXT)}{_type_hint(str(error))}"
    except (FspError, ParameterException) as error:
        return bounded(str(error), MAX_TEXT)
    except RuntimeError as error:  # rcl refused the node (a bad remapping, name, ...)
        return f"cannot start: {_first_line(error)}"
    return None


def _type_hint(message: str) -> str:
    """What to type instead, after rclpy's message of a value of the wrong type."""
    if "expecting type 'DOUBLE'" in message:
        return " (a double needs a decimal point in YAML and on -p: 50.0, not 50)"
    if "expecting type 'STRING'" in message:
        return " (YAML reads unquoted numbers and true/false, yes/no, on/off as other types: quote the text)"
    return ""


def _first_line(error: BaseException | str) -> str:
    """The first non-empty line of an error, bounded (rcl appends its file and line, a backtrace)."""
    lines = [line.strip() for line in str(error).splitlines() if line.strip()]
    default = error if isinstance(error, str) else type(error).__name__
    first = lines[0] if lines else default
    return bounded(first.split(", at /", 1)[0], MAX_TEXT)  # rcl's source locations say nothing to a user


def _thread_failure_hook(nodes: Sequence[Node]) -> Callable[[threading.ExceptHookArgs], None]:
    """A ``threading.excepthook`` that turns an exception escaping any thread into a fatal error
    (of the process's first node: the nodes share one context, so all of them stop)."""
    def hook(failure: threading.ExceptHookArgs) -> None:
        if failure.exc_type is SystemExit:
            return
        detail = f"{failure.exc_type.__name__}: {failure.exc_value}" if failure.exc_value else failure.exc_type.__name__
        name = failure.thread.name if failure.thread is not None else "a background thread"
        reason = f"thread {name} failed: {_first_line(detail)}"
        node = nodes[0]
        if isinstance(node, FspNode):
            node.fail(reason)
        else:
            print(f"error: {reason}", file=sys.stderr)
            node.context.try_shutdown()

    return hook


def parameter_files(arguments: Sequence[str]) -> list[str]:
    """The files given with ``--params-file`` in the ROS arguments of a command line; a ``-p`` without
    ``name:=value`` or an option without its value raises :class:`ConfigError`."""
    files: list[str] = []
    in_ros_arguments = False
    for index, argument in enumerate(arguments):
        if argument == "--ros-args":
            in_ros_arguments = True
        elif argument == "--":
            in_ros_arguments = False
        elif in_ros_arguments and argument in ("--params-file", "-p", "--param"):
            if index + 1 >= len(arguments):
                raise ConfigError(f"{argument} needs a value")
            value = arguments[index + 1]
            if argument == "--params-file":
                files.append(value)
            elif ":=" not in value or value.startswith(":="):
                raise ConfigError(f"{argument} {bounded(value, 60)!r}: a parameter override is NAME:=VALUE")
    return files


def usage(factory: NodeFactory) -> str:
    """The ``--help`` text of a node executable: usage, what the node does (its topics), parameters."""
    module = sys.modules.get(getattr(factory, "__module__", ""), None)
    name = Path(sys.argv[0]).name if sys.argv and sys.argv[0] else "node"
    name = getattr(module, "__name__", name).rsplit(".", 1)[-1] if module is not None else name
    about = plain_text((getattr(module, "__doc__", None) or "").strip())
    specs = node_specs(getattr(module, "SPECS", ()))
    lines = [
        f"usage: ros2 run fsp_ros {name} [--help] [--ros-args [--params-file FILE] [-p NAME:=VALUE] ...]",
        "",
        about,
        "",
        "Exit codes: 0 after SIGINT / SIGTERM; 2 when it cannot start (bad parameters or files) or stops on",
        "a fatal error, with the reason on one line; 130 after a SIGINT while it was still importing.",
        "",
        "parameters (name = default: meaning; `ros2 param describe` gives ranges and choices):",
    ]
    for spec in specs:
        default = spec.default if not isinstance(spec.default, list) or len(spec.default) <= 6 else "[...]"
        flag = " [read-only]" if spec.read_only else ""
        lines.append(f"  {spec.name} = {default!r}: {plain_text(spec.description)}{flag}")
    return "\n".join(lines)


#: A Sphinx role (:mod:`x`, :class:`~a.b.C`), inline literal (``x``) and escaped space (\ ).
_ROLE = re.compile(r":[a-z]+(?::[a-z]+)?:`(~?)([^`<]*?)\s*(?:<[^>]*>)?`")
_LITERAL = re.compile(r"``(.+?)``")


def plain_text(text: str) -> str:
    """Docstring text as a terminal shows it: Sphinx roles as their target (``~`` keeps the last
    dotted part), inline literals without their backquotes, escaped spaces dropped."""
    text = _ROLE.sub(lambda match: match[2].rsplit(".", 1)[-1] if match[1] else match[2], text)
    return _LITERAL.sub(r"\1", text).replace("\\ ", "")
