"""The keys of the nodes' statuses on ``/diagnostics``: snake_case names with the unit last.

A status's message says in words what is going on; its values are keyed by these names, which the
benchmarks, the demo and the tests read (and which a monitoring tool can rely on). Per-leg values
of the saturation monitor are keyed in :func:`fsp_ros.core.monitor.leg_values`, the plant's
mismatches by :meth:`fsp_ros.core.plant.PlantMismatch.active`.

This module imports nothing, so every room above the core may use it.
"""

# -- every node (nodes/node.py) ------------------------------------------------------------------
REJECTED_TOTAL = "rejected_total"
REALTIME_SCHEDULING = "realtime_scheduling"  # what the spinning thread was granted (realtime.*)
OUTPUTS_WITHHELD_TOTAL = "outputs_withheld_total"  # not published: a value was not finite
LAST_REJECTION = "last_rejection"


def rejected(category: str) -> str:
    """The key of the count of messages rejected for ``category`` (e.g. ``rejected_stroke``)."""
    return f"rejected_{category}"


# -- ik_node --------------------------------------------------------------------------------------
MOTION_STATE = "motion_state"
TARGETS_RECEIVED = "targets_received"
TARGETS_VALID = "targets_valid"  # planned, or coalesced: superseded by a newer one before they were
TARGETS_COALESCED = "targets_coalesced"
MOVES_STARTED = "moves_started"
MOVES_REFUSED = "moves_refused"
LAST_REFUSED_MOVE = "last_refused_move"
LAST_PLANNING_TIME = "last_planning_time_s"
TWISTS_RECEIVED = "twists_received"
TWISTS_SCALED = "twists_scaled"  # accepted at a share of the twist: the whole one would leave a limit
LAST_TWIST_SCALE = "last_twist_scale"  # the share of the last accepted twist (1: the whole twist)
TRAJECTORIES_RECEIVED = "trajectories_received"
TRAJECTORIES_STARTED = "trajectories_started"
SPEED_SCALE = "speed_scale"
SOFT_LIMITS = "soft_limits"  # active (a finite bound) or none
TOOL_IN_WORK = "tool_in_work_pose"  # x y z (m) roll pitch yaw (rad) of the setpoint's tool frame in the work frame
MOVE_TIME_LOST = "move_time_lost_s"  # node clock the moves fell behind by: ticks later than max_catch_up periods
TICKS = "ticks"
TICKS_MISSED_TOTAL = "ticks_missed_total"
TICKS_MISSED_PERCENT = "ticks_missed_percent"  # of the ticks due over the last second
COMMANDS_RATE_LIMITED = "commands_rate_limited"  # brought within leg.max_velocity of the one in force
TICK_INTERVAL_P50 = "tick_interval_p50_ms"
TICK_INTERVAL_P99 = "tick_interval_p99_ms"
TICK_COMPUTE_P50 = "tick_compute_p50_us"
TICK_COMPUTE_P99 = "tick_compute_p99_us"
FEEDBACK_TO_COMMAND_P50 = "feedback_to_command_p50_ms"
FEEDBACK_TO_COMMAND_P99 = "feedback_to_command_p99_ms"
COMMANDS_PUBLISHED = "commands_published"
COMMANDS_CLAMPED_TOTAL = "commands_clamped_total"
TICKS_HELD = "ticks_held_refused"  # ticks that held the last command: the new one was refused
COMPENSATION = "compensation"
SATURATION_POLICY = "saturation_policy"
FEEDBACK_CORRECTION = "feedback_correction"
LOAD_SOURCE = "load_source"
FEEDBACK_RECEIVED = "feedback_received"
FEEDBACK_UNMATCHED = "feedback_unmatched"  # no command in force at its stamp, out of order or repeated
CORRECTION = "correction_per_leg_nm"
CORRECTION_HEADROOM = "correction_headroom_per_leg_nm"
LAST_FEEDBACK_ERROR = "last_feedback_error_per_leg_nm"
ESTIMATED_WRENCH = "estimated_wrench"  # Fx Fy Fz (N) Mx My Mz (N·m), fsp_base, gravity included
ESTIMATED_MASS = "estimated_payload_mass_kg"
ESTIMATED_COM_OFFSET = "estimated_com_offset_xy_m"  # fsp_base x, y
LOAD_WRENCH = "load_wrench"  # Fx Fy Fz Mx My Mz of the latest, or that none was received
LOAD_WRENCH_AGE = "load_wrench_age_s"
ON_TARGET = "on_target"
ENABLED = "enabled"
HALTS = "halts"  # halt calls, disables and following-error trips
LAST_HALT_TIME = "last_halt_time_s"  # node clock
FOLLOWING_ERROR = "following_error_m"  # of the latest error sample
FOLLOWING_ERROR_SOURCE = "following_error_source"  # pose estimate, or the leg it was largest on
FOLLOWING_ERROR_FAULTS = "following_error_faults"

# -- ik_node and fk_node --------------------------------------------------------------------------
FEEDBACK_AGE = "leg_length_feedback_age_s"

# -- fk_node --------------------------------------------------------------------------------------
METHOD = "method"
NETWORK = "network"
SOLVES = "solves"
POSES_PUBLISHED = "poses_published"
LAST_ITERATIONS = "last_iterations"
LAST_RESIDUAL = "last_residual_m"

# -- load_simulator -------------------------------------------------------------------------------
PROFILE = "profile"
PROFILE_TIME = "profile_time_s"
DISTURBANCE = "disturbance"  # Fx Fy Fz (N) Mx My Mz (N·m) now
LOAD_WRENCH_PUBLISHED = "load_wrench_published"
LOAD_WRENCH_RULE = "load_wrench_rule"
PROFILE_TICK = "profile_tick"
CLOCK_RESTARTS = "clock_restarts"
COMMANDS_RECEIVED = "commands_received"
COMMANDS_SUPERSEDED = "commands_superseded"  # a newer one was queued behind them
VOLTAGES_RECEIVED = "pzt_voltage_received"
COMMANDS_UNPAIRED = "commands_without_their_voltage"  # it was late: they acted with the latest
FEEDBACK_PUBLISHED = "feedback_published"
FEEDBACK_MODE = "feedback"
NOISE_STD = "noise_std_m"
PLANT = "plant"
REACHED_POSE = "reached_pose"  # x y z (m) roll pitch yaw (rad)
MAX_COMPRESSION = "max_compression_nm"
INTENDED_POSE = "intended_pose"  # x y z (m) roll pitch yaw (rad)
POSITION_ERROR = "reached_minus_intended_position_nm"
ORIENTATION_ERROR = "reached_minus_intended_orientation_nrad"


def mismatch(name: str) -> str:
    """The key of an active plant mismatch (``name`` as :meth:`PlantMismatch.active` gives it)."""
    return f"mismatch_{name}"


# -- saturation_monitor ---------------------------------------------------------------------------
WARN_FRACTION = "warn_fraction"
STALE_TIMEOUT = "stale_timeout_s"

# -- platform_visualizer --------------------------------------------------------------------------
MARKER_ARRAYS_PUBLISHED = "marker_arrays_published"
ESTIMATED_POSE = "estimated_pose"
LEG_LEVELS_AGE = "leg_levels_age_s"

# -- platform_description: ik_node publishes, the others follow (nodes/description.py) -----------
PLATFORM_DIGEST_PUBLISHED = "platform_digest_published"
DESCRIPTION_PUBLICATIONS = "platform_description_publications"
PLATFORM_SOURCE = "platform_source"
PLATFORM_SOURCE_NODE = "platform_source_node"  # the one publisher whose model is followed
PLATFORM_DIGEST = "platform_digest"  # the model in use
DESCRIPTION_DIGEST = "platform_description_digest"  # the model published
DESCRIPTION_ADOPTIONS = "platform_description_adoptions"
DESCRIPTION_OTHER_PUBLISHERS = "platform_description_other_publishers"  # nothing is adopted while listed
