"""``fk_node``: measured leg lengths -> estimated platform pose.

Subscribes ``leg_length_feedback`` (sensor_msgs/JointState, matched by name in any order, best
effort) and publishes ``estimated_pose`` (geometry_msgs/PoseStamped in ``frame_id``, stamp copied
from the feedback) at most ``publish_rate`` times a second: each solve takes the newest feedback
waiting (a queue of one that no callback serves, so feedback in between costs no Python at all),
never a backlog; ``publish_rate`` 0 solves every feedback. ``method``: ``hybrid`` (default; LM
network guess refined by Newton steps, a damped fallback where Newton stalls), ``newton`` (from
the last estimate), ``lm`` or ``bp`` (the network alone). With ``model_path`` empty the network
is trained at start-up from the configured nominal workspace with a fixed seed and cached (see
:mod:`fsp_ros.learning.model_cache`). The network is loaded or trained in the background, so the
node answers from its first second: until the network is ready, ``hybrid`` starts Newton from the
last estimate (or home), ``lm`` and ``bp`` answer nothing. A solve that does not converge gives no
output; its reason is logged (throttled) and counted in the diagnostics. The status is STALE while
no feedback arrived within ``stale_timeout`` (or the node clock jumped back since). A model file
that cannot be used, or any failure while the network is prepared, stops the node: status ERROR,
one line on stderr, exit code 2.
The estimate is the pose of the tool frame (``frames.tool`` in fsp_platform, shared with ik_node
and platform_visualizer: its origin and axes; the former ``motion.pivot`` is an alias of its origin).
The platform model follows ``platform_description`` (``platform_source``, see
:mod:`fsp_ros.nodes.description`).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from geometry_msgs.msg import PoseStamped
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import JointState

from fsp_ros.core.errors import ConfigError, FspError
from fsp_ros.core.forward import (
    DEFAULT_MAX_ITERATIONS,
    DEFAULT_NETWORK_TOLERANCE,
    DEFAULT_TOLERANCE,
    METHODS,
    NETWORK_OF_METHOD,
    NETWORK_ONLY_METHODS,
    FkStatus,
    method_tolerance,
    solve_forward,
)
from fsp_ros.core.frames import Frames, resolve_tool
from fsp_ros.core.monitor import Level
from fsp_ros.core.motion import pivot_positions
from fsp_ros.core.platform import Platform
from fsp_ros.core.rotations import matrix_to_quaternion
from fsp_ros.learning.dataset import workspaces_from_parameters
from fsp_ros.nodes import status_keys
from fsp_ros.nodes.description import PLATFORM_SOURCE_SPECS, DescriptionFollower
from fsp_ros.nodes.messages import Rejected, parse_joint_state, pose_message
from fsp_ros.nodes.node import FspNode, Reception
from fsp_ros.nodes.parameters import PIVOT_SPEC, TOOL_SPEC, ParameterSpec, platform_specs, workspace_specs
from fsp_ros.nodes.runner import run

if TYPE_CHECKING:  # imported in the background thread, off the executor's start-up path
    from fsp_ros.learning.network import FkNetwork, Progress

#: Seconds between two training progress lines in the log.
PROGRESS_PERIOD = 2.0
#: Default ``publish_rate`` (Hz): a quarter of the 1 kHz feedback, a solve's ~0.5 ms a quarter as often.
DEFAULT_PUBLISH_RATE = 250.0
#: Queue of leg_length_feedback while sampled at publish_rate: the newest only.
SAMPLED_DEPTH = 1

SPECS = (
    *platform_specs(),
    *PLATFORM_SOURCE_SPECS,
    TOOL_SPEC,
    PIVOT_SPEC,
    *workspace_specs(read_only=True),
    ParameterSpec("frame_id", "fsp_base", "frame of the published pose estimate"),
    ParameterSpec(
        "method", "hybrid",
        "forward-kinematics method: hybrid (LM network + Newton), newton, lm or bp (network alone)",
        choices=METHODS,
    ),
    ParameterSpec(
        "model_path", "",
        "trained network file (.npz); empty: train at start-up from the nominal workspace and cache "
        "under $ROS_HOME/fsp_ros/fk_models",
        read_only=True,
    ),
    ParameterSpec("training.samples", 2000, "poses sampled for start-up training", read_only=True, bounds=(10, 10**7)),
    ParameterSpec("training.hidden", 30, "hidden units of the network", read_only=True, bounds=(1, 1000)),
    ParameterSpec("training.epochs", 1000, "largest number of training epochs", read_only=True, bounds=(1, 10**6)),
    ParameterSpec(
        "training.seed", 0, "seed of the training data and initial weights", read_only=True, bounds=(0, 2**31 - 1)
    ),
    ParameterSpec(
        "tolerance", DEFAULT_TOLERANCE,
        "largest leg-length residual of a converged iterative solve (m)", bounds=(1e-15, 1e-3),
    ),
    ParameterSpec(
        "network_tolerance", DEFAULT_NETWORK_TOLERANCE,
        "largest leg-length residual accepted from the network alone, methods lm and bp (m)",
        bounds=(1e-15, 1e-2),
    ),
    ParameterSpec(
        "max_iterations", DEFAULT_MAX_ITERATIONS, "Newton iterations per solve", bounds=(1, 1000),
    ),
    ParameterSpec(
        "stale_timeout", 1.0, "status STALE when no leg_length_feedback arrived for this long (s)",
        bounds=(1e-3, 3600.0),
    ),
    ParameterSpec(
        "publish_rate", DEFAULT_PUBLISH_RATE,
        "highest rate of estimated_pose (Hz, steady clock): each solve takes the newest leg_length_feedback "
        "waiting, older ones are dropped unconverted; 0: every feedback is solved",
        read_only=True, bounds=(0.0, 10000.0),
    ),
)


@dataclass(frozen=True)
class FkConfig:
    """Validated settings of the node."""

    platform: Platform
    method: str
    frame_id: str
    tolerance: float  # m, for the solve of the configured method
    max_iterations: int
    stale_timeout: float  # s
    frames: Frames  # its tool frame: the estimate is the tool frame's pose


class FkNode(FspNode[FkConfig]):
    """Forward kinematics of each leg-length measurement."""

    ready_when_built = False  # ready once the network the method needs is (see ready())

    def __init__(self, **kwargs: Any) -> None:
        self.network: FkNetwork | None = None
        self.model_origin = "none (method newton)"
        self.started = False  # True once the network the method needs is ready
        super().__init__("fk_node", SPECS, **kwargs)
        self.last_pose: np.ndarray | None = None
        self.last_feedback: Reception | None = None
        self.solves = 0
        self.published = 0
        self.last_iterations = 0
        self.last_residual = float("nan")
        rate = float(self.get_parameter("publish_rate").value)
        if rate > 0.0:
            newest = QoSProfile(depth=SAMPLED_DEPTH, reliability=ReliabilityPolicy.BEST_EFFORT)
            self.feedback_subscription = self.create_sampled_subscription(JointState, "leg_length_feedback", newest)
            self.create_timer(1.0 / rate, self.take_feedback, clock=Clock(clock_type=ClockType.STEADY_TIME))
        else:
            self.feedback_subscription = self.create_subscription(
                JointState, "leg_length_feedback", self.on_feedback, qos_profile_sensor_data
            )
        self.publisher = self.create_publisher(PoseStamped, "estimated_pose", 100)
        self.description = DescriptionFollower(self)
        if NETWORK_OF_METHOD[self.config.method] is None:
            self.ready()
        else:
            self.model_origin = "being prepared"
            self.stopping = threading.Event()
            self.preparation = threading.Thread(
                target=self.prepare_network, args=(self.parameter_values(),), name="fk_network", daemon=True
            )
            # Started by the first spin, not here: a preparation that fails at once shuts the context
            # down, and it must not do so while this process still builds its other nodes or its
            # executor on that context (they would fail with rcl's "context is not valid" instead).
            self.preparation_start = self.create_timer(0.0, self.start_preparation)

    def start_preparation(self) -> None:
        """Start preparing the network in the background (once, from the first spin of the node)."""
        self.preparation_start.cancel()
        if self.preparation.ident is None:  # an expiry the executor had queued before the cancel
            self.preparation.start()

    def destroy_node(self) -> None:
        """Stop a training still running (it checks between epochs) before the node goes."""
        preparation = getattr(self, "preparation", None)
        if preparation is not None and preparation.is_alive():
            self.stopping.set()
            preparation.join(timeout=30.0)
        super().destroy_node()

    def ready(self) -> None:
        self.started = True
        self.announce_ready(f"method {self.config.method}, network {self.model_origin}")

    def prepare_network(self, values: dict[str, Any]) -> None:
        """Load or train the network the configured method needs (in the background thread)."""
        from fsp_ros.learning.model_cache import TrainingSettings, prepare_model

        kind = NETWORK_OF_METHOD[values["method"]]
        assert kind is not None
        try:
            settings = TrainingSettings(
                samples=values["training.samples"], hidden=values["training.hidden"],
                epochs=values["training.epochs"], seed=values["training.seed"], method=kind,
            )
            workspace = workspaces_from_parameters(values)["nominal"]
            prepared = prepare_model(
                self.config.platform, workspace, settings, values["model_path"],
                progress=self._training_progress(), log=self.get_logger().info,
            )
        except ExternalShutdownException:
            return  # shut down while training
        except FspError as error:
            self.fail(str(error))
            return
        except Exception as error:  # never silent: a dead thread would leave "being prepared" (MemoryError too)
            self.fail(f"the network could not be prepared: {type(error).__name__}: {error}")
            return
        self.model_origin = prepared.origin
        self.network = prepared.network
        self.ready()

    def _training_progress(self) -> Progress:
        last = [-PROGRESS_PERIOD]

        def report(epoch: int, mu: float, train_mse: float, validation_mse: float) -> None:
            if self.stopping.is_set() or not self.context.ok():
                raise ExternalShutdownException()
            now = time.monotonic()
            if now - last[0] >= PROGRESS_PERIOD:
                last[0] = now
                self.get_logger().info(
                    f"training epoch {epoch}: mu {mu:.1e}, train MSE {train_mse:.3e}, "
                    f"validation MSE {validation_mse:.3e} (normalised units)"
                )

        return report

    def build_config(self, values: dict[str, Any]) -> FkConfig:
        platform = Platform.from_parameters(values)
        method = values["method"]
        kind = NETWORK_OF_METHOD[method]
        network = self.network
        if self.started:
            if kind is not None and (network is None or network.method != kind):
                raise ConfigError(
                    f"method {method} needs the {kind.upper()} network, which is prepared at start-up; "
                    f"restart fk_node with method {method}"
                )
            if method in NETWORK_ONLY_METHODS and network is not None and network.platform_digest != platform.digest:
                raise ConfigError(
                    f"method {method} uses the network alone, which was trained for another geometry; "
                    "use hybrid or newton with a changed geometry"
                )
        tolerance = method_tolerance(method, values["tolerance"], values["network_tolerance"])
        return FkConfig(
            platform, method, values["frame_id"], tolerance, values["max_iterations"], values["stale_timeout"],
            Frames(tool=resolve_tool(values["frames.tool"], values["motion.pivot"])),
        )

    def on_feedback(self, message: JointState) -> None:
        """Estimate the pose of this feedback and of all queued behind it (publish_rate 0)."""
        self.estimate([message, *self.take_waiting(self.feedback_subscription)])

    def take_feedback(self) -> None:
        """Estimate the pose of the newest feedback waiting, if one came since the last (publish_rate > 0)."""
        waiting = self.take_waiting(self.feedback_subscription)
        if waiting:
            self.estimate(waiting)

    def estimate(self, messages: list[JointState]) -> None:
        """Estimate the pose of each feedback message, solved as one batch; bad ones counted."""
        accepted: list[tuple[JointState, np.ndarray]] = []
        for item in messages:
            arrays = parse_joint_state(item, ("position",))
            if isinstance(arrays, Rejected):
                self.reject("leg_length_feedback", arrays)
            else:
                accepted.append((item, arrays["position"]))
        if not accepted:
            return
        self.last_feedback = self.received_now()
        config = self.config
        network = self.network
        if network is None and config.method in NETWORK_ONLY_METHODS:
            for _ in accepted:
                self.reject("leg_length_feedback", Rejected("not_ready", "the network is still being prepared"))
            return
        initial = self.last_pose if network is None or config.method == "newton" else None
        solution = solve_forward(
            config.platform, np.array([lengths for _, lengths in accepted]), method=config.method,
            network=network, initial=initial, tolerance=config.tolerance, max_iterations=config.max_iterations,
        )
        self.solves += len(accepted)
        self.last_iterations = int(solution.iterations[-1])
        self.last_residual = float(solution.residual[-1])
        positions = pivot_positions(solution.positions, solution.rotations, config.frames.pivot)
        tilted = any(config.frames.tool[3:])  # the tool's axes are not the platform's
        quaternions = (matrix_to_quaternion(config.frames.tool_pose_in_base(positions, solution.rotations)[1])
                       if tilted else solution.quaternions)
        for index, (item, _) in enumerate(accepted):
            if not solution.converged[index] or not np.all(np.isfinite(solution.poses[index])):
                status = FkStatus(int(solution.status[index]))
                self.reject("leg_length_feedback", Rejected(status.name.lower(), solution.reason(index)))
                continue
            message = pose_message(item.header.stamp, config.frame_id, positions[index], quaternions[index])
            if self.publish_checked((self.publisher, message)):
                self.last_pose = solution.poses[index]
                self.published += 1

    def node_status(self) -> tuple[Level, str, dict[str, Any]]:
        values: dict[str, Any] = {
            status_keys.METHOD: self.config.method,
            status_keys.NETWORK: self.model_origin,
            status_keys.SOLVES: self.solves,
            status_keys.POSES_PUBLISHED: self.published,
            status_keys.LAST_ITERATIONS: self.last_iterations,
            status_keys.LAST_RESIDUAL: self.last_residual,
        }
        age = self.age(self.last_feedback)
        if age is None:
            return Level.STALE, "no leg_length_feedback received yet", values
        values[status_keys.FEEDBACK_AGE] = age
        if age > self.config.stale_timeout:
            return Level.STALE, f"no leg_length_feedback for {age:.2f} s", values
        if not self.started:
            return Level.WARN, "network being prepared: Newton from the last estimate meanwhile", values
        return Level.OK, f"method {self.config.method}", values


def main(args: list[str] | None = None) -> int:
    """Run the node until shut down; exit code 0, or 2 if parameters or the model file are invalid."""
    return run(FkNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
