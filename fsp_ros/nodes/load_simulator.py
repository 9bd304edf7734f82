"""``load_simulator``: the external load on the platform and the leg lengths it really reaches.

Publishes ``load_wrench`` (geometry_msgs/WrenchStamped, best effort): the disturbance of the
configured load profile on top of gravity, in fsp_base axes about the platform origin, stamped with
the instant it was evaluated. The profile is evaluated on a tick at ``publish_rate``; a tick
publishes when the wrench changed by more than ``wrench_deadband`` since the last one published
(:func:`fsp_ros.core.loads.wrench_due`), and while it does not change the last one comes again at
``hold_rate``, a keep-alive for the subscribers' staleness timeouts (ik_node's ``wrench_timeout``).
While the load is steady (the profile constant for two keep-alive periods ahead,
:meth:`fsp_ros.core.loads.LoadProfile.next_change`; no moment arm that the platform's orientation
turns; no command waiting) the profile's tick pauses and the keep-alive tick alone runs: a node
at rest wakes at ``hold_rate``, not at ``publish_rate``.

Subscribes ``leg_lengths`` (sensor_msgs/JointState, ``position`` = commanded lengths) and
``pzt_voltage`` (std_msgs/Float64MultiArray, the stacks' drive voltages, V), and publishes
``leg_length_feedback`` (JointState, best effort): ``position`` = the geometric leg lengths reached
as the sensor reads them (m), ``effort`` = the true axial forces (N).

The plant (:class:`fsp_ros.core.plant.Plant`) differs from the controller's model as the ``plant.``
parameters say (all default off: the plant of the paper). With hysteresis a command is the pair of
a ``leg_lengths`` message and the ``pzt_voltage`` message published with it (ik_node publishes one
of each per command, in either order of arrival): it acts once both are in, or with the latest
voltage when its own has not come within ``VOLTAGE_WAIT``. Without hysteresis the voltage makes no
difference to the lengths and each command acts at once; before any voltage arrives the stack
delivers exactly the share of ``L`` asked of it.

Feedback timing:

- ``feedback_stream: false`` (default): every new command is answered at once, stamped with the
  command's stamp; when the load changes while the command holds, the lengths are published again
  (stamped with the current time) on a profile tick, at most at ``feedback_rate``.
- ``feedback_stream: true``: the sensor samples at ``feedback_rate`` whether or not anything
  changes, as a real one does; a new command shows in the next sample. Every sample is stamped with
  the instant it was taken (look up the command in force then by it). The simulator steps at
  ``feedback_rate``, with a latency at ``plant.step_rate``, and after every input message: a step
  takes the stream's sample when it is due and delivers each sample ``plant.feedback_latency``
  after it was taken, to within one step. An actuator lag or a latency needs the stream: there is
  no reading at the instant of a command then.

Commands that queued up while the node was busy are superseded by the newest. The profile clock
restarts whenever a profile parameter changes; a change of a ``plant.`` or platform parameter
starts a new plant with its legs at the command in force.

When the node clock jumps back or changes source (``use_sim_time`` with a ``/clock`` that goes back),
the simulation starts over at the jump: the profile clock restarts from the profile's origin, the
plant's clock restarts with the legs where they are (a lag goes on from there), the sensor stream
samples again from the new time, samples still held for the latency are dropped (they were taken
before the jump) and the next tick publishes the load.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import WrenchStamped
from rclpy.clock import TimeJump
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from rclpy.timer import Timer
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from fsp_ros.core.errors import ConfigError
from fsp_ros.core.hysteresis import MAX_THRESHOLD_SPAN, HysteresisShape
from fsp_ros.core.loads import PARAMETER_PREFIX, PROFILE_KINDS, LoadProfile, wrench_due
from fsp_ros.core.monitor import Level
from fsp_ros.core.plant import PLANT_PREFIX as PLANT
from fsp_ros.core.plant import Plant, PlantMismatch, PlantState, pose_error
from fsp_ros.core.platform import Platform
from fsp_ros.core.rotations import FloatArray, rpy_to_matrix
from fsp_ros.core.sensor import SensorStream
from fsp_ros.nodes import status_keys
from fsp_ros.nodes.messages import (
    Rejected,
    joint_state_message,
    parse_joint_state,
    parse_leg_array,
    wrench_message,
)
from fsp_ros.nodes.node import FspNode
from fsp_ros.nodes.parameters import MAX_LOAD_MASS, ParameterSpec, platform_specs
from fsp_ros.nodes.runner import run

#: History depth of the reliable inputs: 0.1 s of a 1 kHz command stream may wait (the newest acts).
INPUT_DEPTH = 100
#: Longest wait of a command for its pzt_voltage before it acts with the latest voltage (s).
VOLTAGE_WAIT = 0.02
#: Default wrench_deadband (N, N·m). At home one unit of each of the six wrench components, signs
#: the worst, moves the platform origin by 2.8 nm per N (legs of k = E A / t = 2.26e9 N/m; the
#: compliance (Jᵀ k J)⁻¹ of config/fsp_params.yaml): 1e-4 leaves an unpublished change below 0.3 pm,
#: far below 0.01 nm (3.6 mN).
WRENCH_DEADBAND = 1e-4

_DEFAULT_PROFILE = LoadProfile()
_DEFAULT_SHAPE = HysteresisShape()
_PROFILE_DESCRIPTIONS = {
    "kind": "load profile: nominal (gravity only), step, sine, shock or mass_change",
    "direction": "axis of the disturbance force in fsp_base [x, y, z] (normalised; -z adds to gravity)",
    "step_force": "force of the step profile along the direction (N)",
    "step_time": "profile time of the step (s)",
    "sine_amplitude": "amplitude of the sine profile along the direction (N)",
    "sine_frequency": "frequency of the sine profile (Hz)",
    "shock_force": "largest peak of a shock impulse along the direction (N)",
    "shock_interval": "one shock impulse per window of this length, at a random offset (s)",
    "shock_duration": "length of one half-sine shock impulse (s)",
    "seed": "seed of the random shock impulses",
    "mass_change": "payload mass added at mass_change_time, its weight along -z (kg)",
    "mass_change_time": "profile time of the mass change (s)",
    "application_point": "where the disturbance force acts, in fsp_platform [x, y, z] (m)",
}
_PROFILE_CHOICES = {"kind": PROFILE_KINDS}
#: Largest disturbance force of a profile (N): ten times what the six shipped stacks hold at full
#: voltage (6 x 170 N blocking force), the weight of MAX_LOAD_MASS.
MAX_PROFILE_FORCE = 1.0e4
#: Ranges of the profile parameters: forces (N) and masses (kg) within what the platform could ever
#: carry, the sine's frequency (Hz) up to a tenth of the largest publish_rate, shock windows (s) no
#: shorter than a tick of that rate.
_PROFILE_BOUNDS: dict[str, tuple[float, float]] = {
    "step_force": (-MAX_PROFILE_FORCE, MAX_PROFILE_FORCE),
    "sine_amplitude": (-MAX_PROFILE_FORCE, MAX_PROFILE_FORCE),
    "shock_force": (0.0, MAX_PROFILE_FORCE),
    "mass_change": (-MAX_LOAD_MASS, MAX_LOAD_MASS),
    "sine_frequency": (1e-3, 1e3),
    "shock_interval": (1e-4, 3600.0),
    "shock_duration": (1e-4, 3600.0),
    "seed": (0, 2**31 - 1),
}


def _profile_default(name: str) -> Any:
    value = getattr(_DEFAULT_PROFILE, name)
    return list(value) if isinstance(value, tuple) else value


SPECS = (
    *platform_specs(),
    ParameterSpec("frame_id", "fsp_base", "frame of the published load wrench"),
    ParameterSpec(
        "publish_rate", 1000.0,
        "rate at which the load profile is evaluated; a tick publishes load_wrench when it changed by more "
        "than wrench_deadband, else at hold_rate; paused while the load is steady (Hz)",
        bounds=(0.1, 10000.0),
    ),
    ParameterSpec(
        "wrench_deadband", WRENCH_DEADBAND,
        "smallest change of any load_wrench component since the last one published that publishes it at "
        "once (N, N·m); the default moves the platform by less than 0.3 pm",
        bounds=(0.0, 1.0e3),
    ),
    ParameterSpec(
        "hold_rate", 10.0,
        "rate at which an unchanged load_wrench is published again, a keep-alive (Hz), at most publish_rate; "
        "keep it above 1 / wrench_timeout of ik_node (2 Hz at 0.5 s), or the controller takes the load as stale",
        bounds=(0.1, 10000.0),
    ),
    ParameterSpec(
        "feedback_rate", 100.0,
        "rate of the sensor stream with feedback_stream true; otherwise the highest rate at which the "
        "reached lengths are published again while a command holds and the load changes (Hz)",
        bounds=(0.1, 10000.0),
    ),
    ParameterSpec(
        "feedback_stream", False,
        "true: leg_length_feedback is a sensor stream at feedback_rate, each sample stamped with its "
        "sampling time; false: each command answered at once with its own stamp",
    ),
    ParameterSpec(
        "noise_std", 0.0, "standard deviation of the Gaussian leg-length sensor noise (m)",
        bounds=(0.0, 1e-3),
    ),
    ParameterSpec("noise_seed", 0, "seed of the sensor noise, the plant's only random draw", bounds=(0, 2**31 - 1)),
    ParameterSpec(
        PLANT + "stiffness_scale", [1.0] * 6,
        "each leg's true PZT stack stiffness over the model's k = E A / t, 6 values > 0 (dimensionless)",
    ),
    ParameterSpec(
        PLANT + "mass_offset", 0.0, "true payload mass minus load.mass (kg)",
        bounds=(-MAX_LOAD_MASS, MAX_LOAD_MASS),
    ),
    ParameterSpec(
        PLANT + "com_offset", [0.0, 0.0, 0.0],
        "true centre of mass minus load.com, in fsp_platform [x, y, z] (m)",
    ),
    ParameterSpec(
        PLANT + "hysteresis.fraction", _DEFAULT_SHAPE.fraction,
        "widest gap of the stacks' extension-voltage loop as a fraction of the free stroke "
        "n d33 (V_max - V_min); 0 for none (open-loop PZT stacks: 0.1-0.15)",
        bounds=(0.0, 0.5),
    ),
    ParameterSpec(
        PLANT + "hysteresis.operators", _DEFAULT_SHAPE.operators,
        "number of play operators of the Prandtl-Ishlinskii hysteresis (more: a smoother loop)",
        bounds=(1, 1000),
    ),
    ParameterSpec(
        PLANT + "hysteresis.threshold_span", _DEFAULT_SHAPE.threshold_span,
        "largest play threshold as a fraction of V_max - V_min: the voltage after a reversal over "
        "which the branch turns (dimensionless)",
        bounds=(1e-3, MAX_THRESHOLD_SPAN),
    ),
    ParameterSpec(
        PLANT + "actuator_time_constant", 0.0,
        "time constant of each leg's first-order lag to its command (s); 0 for none; needs feedback_stream",
        bounds=(0.0, 10.0),
    ),
    ParameterSpec(
        PLANT + "feedback_latency", 0.0,
        "delay from a sensor sample to its leg_length_feedback message (s); needs feedback_stream",
        bounds=(0.0, 1.0),
    ),
    ParameterSpec(
        PLANT + "sensor_resolution", 0.0,
        "quantum the sensor rounds each length to (m); 0 for none", bounds=(0.0, 1e-3),
    ),
    ParameterSpec(
        PLANT + "step_rate", 1000.0,
        "rate of the simulator's step with a latency: it takes the stream's samples and delivers them "
        "(Hz); at least feedback_rate",
        bounds=(1.0, 100000.0),
    ),
    *(
        ParameterSpec(
            PARAMETER_PREFIX + item.name, _profile_default(item.name), _PROFILE_DESCRIPTIONS[item.name],
            choices=_PROFILE_CHOICES.get(item.name), bounds=_PROFILE_BOUNDS.get(item.name),
        )
        for item in fields(LoadProfile)
        if item.name in _PROFILE_DESCRIPTIONS
    ),
)


@dataclass(frozen=True)
class SimulatorConfig:
    """Validated settings of the node."""

    platform: Platform  # the controller's model, as configured
    mismatch: PlantMismatch  # how the plant differs from it
    profile: LoadProfile
    frame_id: str
    publish_rate: float  # Hz, the profile's tick
    wrench_deadband: float  # N, N·m
    hold_rate: float  # Hz, the keep-alive of an unchanged load_wrench
    feedback_rate: float  # Hz
    stream: bool
    step_rate: float  # Hz
    noise_seed: int


@dataclass
class WaitingCommand:
    """A command that waits for its pzt_voltage."""

    lengths: FloatArray  # (6,) m
    stamp: Time
    since: float  # node clock, s


class LoadSimulator(FspNode[SimulatorConfig]):
    """Load profile publisher and the platform plant."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("load_simulator", SPECS, **kwargs)
        self.profile_origin = self.seconds_now()
        self.plant = Plant(self.config.platform, self.config.mismatch)
        self.stream: SensorStream[Time] = SensorStream(
            self.plant, self.config.feedback_rate, np.random.default_rng(self.config.noise_seed))
        self.voltage: FloatArray | None = None  # (6,) latest pzt_voltage, V
        self.balance = 0  # voltages minus commands since the first voltage (pairing with hysteresis)
        self.waiting: WaitingCommand | None = None
        self.sampled_command = False  # the stream has sampled the command in force
        self.reached_wrench: np.ndarray | None = None
        self.resettled_at = -np.inf  # node clock of the last feedback published by the tick, s
        self.published_wrench: FloatArray | None = None  # (6,) the last load_wrench published, N / N·m
        self.published_at = -np.inf  # node clock when it was, s
        self.wrenches = 0  # load_wrench messages published
        self.clock_epoch_seen = self.clock_epoch
        self.jumped_to = self.seconds_now()  # node clock just after the last jump, s
        self.clock_restarts = 0  # times the simulation started over at a clock jump
        self.commands = 0
        self.superseded = 0
        self.voltages = 0
        self.unpaired = 0
        self.feedbacks = 0
        self.wrench_publisher = self.create_publisher(WrenchStamped, "load_wrench", qos_profile_sensor_data)
        self.feedback_publisher = self.create_publisher(
            JointState, "leg_length_feedback", qos_profile_sensor_data
        )
        self.command_subscription = self.create_subscription(
            JointState, "leg_lengths", self.on_command, QoSProfile(depth=INPUT_DEPTH)
        )
        self.voltage_subscription = self.create_subscription(
            Float64MultiArray, "pzt_voltage", self.on_voltage, QoSProfile(depth=INPUT_DEPTH)
        )
        self.timer: Timer = self.create_timer(1.0 / self.config.publish_rate, self.on_tick)
        self.paused = False  # the profile's tick is paused: the load is steady, the keep-alive ticks
        self.keepalive_timer: Timer = self.create_timer(1.0 / self.config.hold_rate, self.on_keepalive)
        self.sensor_timer: Timer | None = None  # the simulator's step, while streaming
        self.arrange_timers(None)

    def build_config(self, values: dict[str, Any]) -> SimulatorConfig:
        platform = Platform.from_parameters(values)
        profile_values = {**values, PARAMETER_PREFIX + "gravity": platform.gravity}
        mismatch = PlantMismatch.from_parameters(values)
        if platform.mass + mismatch.mass_offset < 0.0:
            raise ConfigError(
                f"{PLANT}mass_offset {mismatch.mass_offset:g} kg leaves a negative true payload "
                f"(load.mass is {platform.mass:g} kg)"
            )
        if mismatch.feedback_latency > 0.0 and values["feedback_rate"] > values[PLANT + "step_rate"]:
            raise ConfigError(
                f"feedback_rate ({values['feedback_rate']:g} Hz) must not exceed {PLANT}step_rate "
                f"({values[PLANT + 'step_rate']:g} Hz): with a latency the step takes the samples"
            )
        if values["hold_rate"] > values["publish_rate"]:
            raise ConfigError(
                f"hold_rate ({values['hold_rate']:g} Hz) must not exceed publish_rate "
                f"({values['publish_rate']:g} Hz): the keep-alive is published on a profile tick"
            )
        if mismatch.dynamic and not values["feedback_stream"]:
            raise ConfigError(
                f"{PLANT}actuator_time_constant and {PLANT}feedback_latency need feedback_stream: true "
                "(a lagging leg or a late sensor has no reading at the instant of a command)"
            )
        return SimulatorConfig(
            platform=platform,
            mismatch=mismatch,
            profile=LoadProfile.from_parameters(profile_values),
            frame_id=values["frame_id"],
            publish_rate=values["publish_rate"],
            wrench_deadband=values["wrench_deadband"],
            hold_rate=values["hold_rate"],
            feedback_rate=values["feedback_rate"],
            stream=values["feedback_stream"],
            step_rate=values[PLANT + "step_rate"],
            noise_seed=values["noise_seed"],
        )

    def apply_config(self, config: SimulatorConfig) -> None:
        old = self.config
        super().apply_config(config)
        if config.profile != old.profile:
            self.profile_origin = self.seconds_now()
            self.get_logger().info(f"load profile {config.profile.kind} (profile clock restarted)")
        self.resume_ticks()  # whatever changed, the next tick decides again
        if config.noise_seed != old.noise_seed:
            self.stream.rng = np.random.default_rng(config.noise_seed)
        if config.mismatch != old.mismatch or config.platform.to_parameters() != old.platform.to_parameters():
            previous, self.plant = self.plant, Plant(config.platform, config.mismatch)
            self.plant.take_over(previous, self.seconds_now())
            self.stream.replace_plant(self.plant)
        self.stream.rate = config.feedback_rate
        if config.publish_rate != old.publish_rate:
            self.timer.cancel()
            self.destroy_timer(self.timer)
            self.timer = self.create_timer(1.0 / config.publish_rate, self.on_tick)
        if config.hold_rate != old.hold_rate:
            self.keepalive_timer.cancel()
            self.destroy_timer(self.keepalive_timer)
            self.keepalive_timer = self.create_timer(1.0 / config.hold_rate, self.on_keepalive)
        self.arrange_timers(old)

    def arrange_timers(self, old: SimulatorConfig | None) -> None:
        """The sensor timer while streaming: at feedback_rate, or with a latency at plant.step_rate."""
        if old is not None and _timing(self.config) == _timing(old):
            return
        if self.sensor_timer is not None:
            self.sensor_timer.cancel()
            self.destroy_timer(self.sensor_timer)
            self.sensor_timer = None
        config = self.config
        if config.mismatch.feedback_latency == 0.0:
            for reading in self.stream.delivered(np.inf):  # nothing stays held once the latency is gone
                self.publish_feedback(reading.stamp, reading.measured, reading.forces)
        if config.stream:
            self.stream.restart(self.seconds_now())
            self.sensor_timer = self.create_timer(self.step_period(), self.on_step)

    def step_period(self) -> float:
        """Period of the simulator's step (s): the stream's, or with a latency plant.step_rate's."""
        config = self.config
        return 1.0 / (config.step_rate if config.mismatch.feedback_latency > 0.0 else config.feedback_rate)

    def profile_time(self) -> float:
        """Seconds since the profile started (node clock)."""
        return self.seconds_now() - self.profile_origin

    def _on_clock_jump(self, jump: TimeJump) -> None:
        super()._on_clock_jump(jump)
        self.jumped_to = self.seconds_now()

    def follow_clock(self) -> None:
        """After the node clock jumped back or changed source, the simulation starts over at the jump:
        the profile from its origin, the plant's clock and the sensor stream from the jump's instant;
        samples held for the latency (taken before) are dropped and the next tick publishes the load."""
        if self.clock_epoch == self.clock_epoch_seen:
            return
        self.clock_epoch_seen = self.clock_epoch
        self.clock_restarts += 1
        now = min(self.jumped_to, self.seconds_now())
        self.profile_origin = now
        self.plant.restart_clock(now)
        self.stream.restart(now)
        self.resettled_at = -np.inf
        self.published_wrench, self.published_at = None, -np.inf
        if self.waiting is not None:
            self.waiting.since = now
        self.resume_ticks()
        self.get_logger().info(f"clock jump: load profile {self.config.profile.kind} and plant restarted at {now:.6g} s")

    def true_wrench(self) -> np.ndarray:
        """The disturbance now, turned with the platform's last reached orientation."""
        reached = self.plant.reached
        rotation = None if reached is None else rpy_to_matrix(reached.poses[0, 3:])
        return self.config.profile.wrench(self.profile_time(), rotation)

    # -- input ------------------------------------------------------------------------------------
    def on_command(self, message: JointState) -> None:
        """Take the newest valid command of this one and those queued behind it; then a step if streaming.

        The platform goes straight to the newest command: older ones still queued are checked and
        counted as superseded, not simulated.
        """
        self.follow_clock()
        self.take_commands(message)
        if self.config.stream:
            self.on_step()

    def take_commands(self, message: JointState) -> None:
        """The newest valid command of ``message`` and those queued behind it acts, or waits for its voltage."""
        newest: tuple[JointState, np.ndarray] | None = None
        for item in [message, *self.take_waiting(self.command_subscription)]:
            arrays = parse_joint_state(item, ("position",))
            if isinstance(arrays, Rejected):
                self.reject("leg_lengths", arrays)
                continue
            self.commands += 1
            self.balance -= 1
            if newest is not None:
                self.superseded += 1
            newest = (item, arrays["position"])
        if newest is None:
            return
        command_message, lengths = newest
        if self.pairing() and self.balance < 0:
            if self.waiting is not None:
                self.superseded += 1
            self.waiting = WaitingCommand(lengths, command_message.header.stamp, self.seconds_now())
            self.resume_ticks()  # the tick gives it VOLTAGE_WAIT
            return
        self.waiting = None
        self.act(lengths, command_message.header.stamp)

    def on_voltage(self, message: Float64MultiArray) -> None:
        """Take the newest valid drive voltages; then a step if streaming."""
        self.follow_clock()
        self.take_voltages(message)
        if self.config.stream:
            self.on_step()

    def take_voltages(self, message: Float64MultiArray) -> None:
        """The newest valid drive voltages of ``message`` and those queued behind it; a command waiting
        for them acts once they are all in."""
        newest: np.ndarray | None = None
        for item in [message, *self.take_waiting(self.voltage_subscription)]:
            voltages = parse_leg_array(item, "pzt_voltage")
            if isinstance(voltages, Rejected):
                self.reject("pzt_voltage", voltages)
                continue
            self.voltages += 1
            if self.voltage is None:  # pairing starts here: the first voltage is the command in force's, if any
                in_force = self.plant.command_lengths
                self.balance = 1 if in_force is None else 0
                newest = self.voltage = voltages
                if in_force is not None and self.config.mismatch.hysteresis.enabled:
                    self.act(in_force, self.get_clock().now().to_msg())
                continue
            self.balance += 1
            newest = self.voltage = voltages
        if newest is None:
            return
        if not self.pairing() and self.balance <= 0:  # the voltage of the command in force
            self.plant.note_voltages(newest)
        if self.waiting is not None and self.balance >= 0:
            waiting, self.waiting = self.waiting, None
            self.act(waiting.lengths, waiting.stamp)

    def pairing(self) -> bool:
        """True when a command has to wait for its voltage: only hysteresis makes the voltage matter."""
        return self.voltage is not None and self.config.mismatch.hysteresis.enabled

    def act(self, lengths: FloatArray, stamp: Time) -> None:
        """The command ``lengths`` (m) acts on the plant now; answered at once unless the sensor streams."""
        self.plant.command(lengths, self.voltage, self.seconds_now())
        self.sampled_command = False
        if self.config.stream:
            return  # the stream's next sample shows it
        state = self.settle(self.true_wrench())
        if state is not None:
            self.publish_feedback(stamp, self.plant.measure(state, self.stream.rng), state.forces[0])

    def settle(self, wrench: np.ndarray) -> PlantState | None:
        """The equilibrium under ``wrench`` now; None (the command counted as unreachable) if there is none."""
        state = self.plant.settle(wrench)
        self.reached_wrench = wrench
        if not state.converged[0]:
            self.reject("leg_lengths", Rejected("unreachable", f"command not reachable: {state.reasons[0]}"))
            return None
        return state

    # -- output -----------------------------------------------------------------------------------
    def publish_feedback(self, stamp: Time, measured: FloatArray, forces: FloatArray) -> None:
        self.feedbacks += self.publish_checked((self.feedback_publisher, joint_state_message(stamp, measured, forces)))

    def on_tick(self) -> None:
        """Publish the load when it changed or the keep-alive is due; re-settle a held command when it
        changed (no stream); a late voltage."""
        self.follow_clock()
        config = self.config
        wrench = self.true_wrench()
        now = self.get_clock().now()
        stamp = now.to_msg()
        seconds = now.nanoseconds * 1e-9
        tick_period = 1.0 / (config.hold_rate if self.paused else config.publish_rate)
        if wrench_due(wrench, self.published_wrench, seconds - self.published_at, config.wrench_deadband,
                      1.0 / config.hold_rate, tick_period) and self.publish_checked(
                (self.wrench_publisher, wrench_message(stamp, config.frame_id, wrench))):
            self.published_wrench, self.published_at = wrench, seconds
            self.wrenches += 1
        if self.waiting is not None and seconds - self.waiting.since >= VOLTAGE_WAIT:
            waiting, self.waiting = self.waiting, None
            self.unpaired += 1
            self.balance = 0
            self.act(waiting.lengths, waiting.stamp)
        if not self.config.stream and self.plant.command_lengths is not None:
            due = seconds - self.resettled_at >= 1.0 / self.config.feedback_rate
            if due and (self.reached_wrench is None or not np.array_equal(wrench, self.reached_wrench)):
                self.resettled_at = seconds
                state = self.settle(wrench)
                if state is not None:
                    self.publish_feedback(stamp, self.plant.measure(state, self.stream.rng), state.forces[0])
        if self.steady(wrench):
            if not self.paused:
                self.timer.cancel()
                self.paused = True
        else:
            self.resume_ticks()

    def on_keepalive(self) -> None:
        """While the profile's tick is paused, the tick at hold_rate."""
        if self.paused:
            self.on_tick()

    def resume_ticks(self) -> None:
        """The profile's tick runs again at publish_rate: a new timer (under rclpy's events executor a
        cancelled timer reset from another timer's callback stayed idle)."""
        if self.paused:
            self.paused = False
            self.destroy_timer(self.timer)
            self.timer = self.create_timer(1.0 / self.config.publish_rate, self.on_tick)

    def steady(self, wrench: FloatArray) -> bool:
        """Whether the load stays ``wrench`` for two keep-alive periods at least, so that the profile's tick
        can pause: the profile does not change within them, the platform's orientation cannot change it
        (no force, or the force at the platform origin), no command waits for its voltage and a held one
        was settled under it."""
        config = self.config
        profile_time = self.profile_time()
        if config.profile.next_change(profile_time) - profile_time <= 2.0 / config.hold_rate:
            return False
        if any(config.profile.application_point) and np.any(wrench[:3] != 0.0):
            return False
        if self.waiting is not None:
            return False
        held = not config.stream and self.plant.command_lengths is not None
        return not held or (self.reached_wrench is not None and np.array_equal(wrench, self.reached_wrench))

    def on_step(self) -> None:
        """The simulator's step: the stream's sample when it is due, and the delayed samples whose time has come.

        Also run after each input message, so that a timer period the process was late for costs no
        sample while messages keep it busy.
        """
        self.follow_clock()
        now = self.get_clock().now()
        seconds = now.nanoseconds * 1e-9
        state = self.stream.sample_if_due(seconds, now.to_msg(), self.true_wrench(), 0.5 * self.step_period())
        if state is not None:
            if not state.converged[0] and not self.sampled_command:  # counted once per command, not per sample
                self.reject("leg_lengths", Rejected("unreachable", f"command not reachable: {state.reasons[0]}"))
            self.sampled_command = True
        for reading in self.stream.delivered(seconds):
            self.publish_feedback(reading.stamp, reading.measured, reading.forces)

    # -- diagnostics ------------------------------------------------------------------------------
    def node_status(self) -> tuple[Level, str, dict[str, Any]]:
        self.follow_clock()
        wrench = self.true_wrench()
        config = self.config
        mismatches = config.mismatch.active()
        values: dict[str, Any] = {
            status_keys.PROFILE: config.profile.kind,
            status_keys.PROFILE_TIME: self.profile_time(),
            status_keys.DISTURBANCE: " ".join(f"{v:.6g}" for v in wrench),
            status_keys.LOAD_WRENCH_PUBLISHED: self.wrenches,
            status_keys.LOAD_WRENCH_RULE: (
                f"profile evaluated at {config.publish_rate:g} Hz, published on a change > "
                f"{config.wrench_deadband:g} N or N·m, else at {config.hold_rate:g} Hz"
            ),
            status_keys.PROFILE_TICK: "paused (steady load), keep-alive tick only" if self.paused else "running",
            status_keys.CLOCK_RESTARTS: self.clock_restarts,
            status_keys.COMMANDS_RECEIVED: self.commands,
            status_keys.COMMANDS_SUPERSEDED: self.superseded,
            status_keys.VOLTAGES_RECEIVED: self.voltages,
            status_keys.COMMANDS_UNPAIRED: self.unpaired,
            status_keys.FEEDBACK_PUBLISHED: self.feedbacks,
            status_keys.FEEDBACK_MODE: (
                f"stream at {config.feedback_rate:g} Hz, stamped with the sampling time" if config.stream
                else "each command answered with its stamp"
            ),
            status_keys.NOISE_STD: config.mismatch.noise_std,
            status_keys.PLANT: "the model (no mismatch)" if not mismatches else f"{len(mismatches)} mismatch(es)",
        }
        values.update({status_keys.mismatch(name): text for name, text in mismatches.items()})
        reached = self.plant.reached
        if reached is not None:
            values[status_keys.REACHED_POSE] = " ".join(f"{v:.12g}" for v in reached.poses[0])
            values[status_keys.MAX_COMPRESSION] = float(np.max(reached.compression)) * 1e9
            intended = self.plant.intended_pose(wrench)
            if intended is not None:
                position, angle = pose_error(reached.poses[0], intended)
                values[status_keys.INTENDED_POSE] = " ".join(f"{v:.12g}" for v in intended)
                values[status_keys.POSITION_ERROR] = position * 1e9
                values[status_keys.ORIENTATION_ERROR] = angle * 1e9
        return Level.OK, f"profile {config.profile.kind}", values


def _timing(config: SimulatorConfig) -> tuple[bool, float, float, bool]:
    """What the sensor timer depends on."""
    return config.stream, config.feedback_rate, config.step_rate, config.mismatch.feedback_latency > 0.0


def main(args: list[str] | None = None) -> int:
    """Run the node until shut down; exit code 0, or 2 if the parameters are invalid."""
    return run(LoadSimulator, args)


if __name__ == "__main__":
    raise SystemExit(main())
