# fsp_ros parameters (ROS 2 parameters file). SI units throughout: m, rad, kg, N, Pa, V, s.
#
# The `/**` section (last) is the platform model every node shares; each node has its own section.
# Default geometry (this project's Tables 1-2, the paper's own tables are not available): a
# symmetric 6-6 hexapod, base hinge radius 150 mm with pairs at 0/120/240 deg +- 8 deg, platform
# hinge radius 100 mm with pairs at 60/180/300 deg +- 11.75 deg, home height 270 mm. Every leg is
# 287.233 mm long at home with cos(alpha) = 0.9400 to the vertical, which is what the paper's
# mean leg figures imply (see README). Coordinates are rounded to 1 nm.

# Node sections (`/**/<node>` matches the node in any namespace). Every parameter is documented in
# its descriptor: `ros2 param describe /<node> <name>`. They come before the shared `/**` section on
# purpose: rcl gives a later-listed section precedence, and `-p name:=value` overrides on the command
# line are filed under `/**`, so this order lets `-p` override a node's value from this file.
/**/ik_node:
  ros__parameters:
    frame_id: fsp_base
    control_rate: 1000.0        # Hz, the control loop
    hold_rate: 10.0             # Hz, an unchanged command is published again at this rate
    planning_share: 0.5         # largest share of a core spent planning (on its own thread) under a fast target stream
    max_catch_up: 5             # control periods a late tick advances the setpoint by at most
    ticks_missed_warn: 1.0      # %, status WARN above this share of the last second's ticks missed
    supervision_rate: 50.0      # Hz, pose estimates taken for on-target and the following error
    command_deadband: 1.0e-11   # m, a tick publishes when a commanded length moved more than this since the last published one
    pose_rate: 100.0            # Hz, setpoint_pose and work_pose while moving (0: every command)
    motion:
      max_linear_velocity: 0.005       # m/s of the pivot point
      max_linear_acceleration: 0.05    # m/s^2
      max_angular_velocity: 0.05       # rad/s
      max_angular_acceleration: 0.5    # rad/s^2
      max_duration: 300.0              # s, a longer move is refused before its path is checked
    speed_scale: 1.0            # (0, 1]: the next move or trajectory at this share of the speed limits (times stretched)
    twist_timeout: 0.1          # s a target_twist is held: with no newer one its path decelerates to rest (dead-man)
    # The work frame in fsp_base, [x, y, z, roll, pitch, yaw] (m, rad; R = Rz(yaw) Ry(pitch) Rx(roll)). The tool
    # frame (frames.tool) is shared by ik_node, fk_node and platform_visualizer: it is in the /** section below.
    frames:
      work: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
      work_id: fsp_work         # frame_id of targets given in the work frame, and of work_pose
      tool_id: fsp_tool         # frame_id of targets relative to the setpoint, in the tool frame
    # Soft limits of the tool frame in the work frame, [x, y, z, roll, pitch, yaw] (m, rad): every path is
    # checked to stay within them. .inf / -.inf: no limit (YAML's infinities).
    limits:
      work_min: [-.inf, -.inf, -.inf, -.inf, -.inf, -.inf]
      work_max: [.inf, .inf, .inf, .inf, .inf, .inf]
    feedback_correction: integral      # integral | off
    correction:
      gain: 50.0                # 1/s (the step per feedback sample is min(gain * interval, 1))
      limit: 2.0e-7             # m, largest correction of a leg; held there with status ERROR
      settle_time: 0.05         # s after a move's end before feedback feeds the correction (the legs lag)
    on_target:                  # a move is done when the errors stay within both windows for the dwell
      position_window: 1.0e-8   # m, estimate (or a leg, without one) against the setpoint
      orientation_window: 1.0e-7  # rad
      dwell: 0.05               # s
      timeout: 5.0              # s after the setpoint came to rest: a MoveTo goal not on target aborts
    following_error:            # an error over a limit for the duration: halt, ERROR, moves refused until clear_fault
      limit: 1.0e-3             # m, estimated pivot against the setpoint in force at its stamp
      leg_limit: 1.0e-3         # m, a measured leg against the setpoint's (used without a recent estimate)
      duration: 0.1             # s
    feedback_timeout: 0.1       # s without leg_length_feedback -> correction frozen, WARN
    feedback_stamp_tolerance: 0.05  # s a feedback stamp may lie ahead of the node clock; later ones are rejected
    load_source: topic          # topic (load_wrench) | estimated (from the feedback) | nominal
    estimate_time_constant: 0.05  # s, low-pass of the load estimate
    compensate: true            # command ℓ + δ + c and drive the PZT stacks
    saturation_policy: reject   # reject | clamp (clamped commands are published with status ERROR)
    wrench_timeout: 0.5         # s; an older load_wrench is stale -> nominal load, WARN
    max_condition_number: 1000.0
    quaternion_tolerance: 0.001 # |‖q‖ - 1| normalised within this, rejected beyond
    target_depth: 1000          # target_pose history (reliable); the newest queued target wins
    diagnostics_period: 1.0     # s
    warn_throttle: 1.0          # s
    executor: events
    # The 1 kHz tick's thread: SCHED_FIFO at this priority, memory locked, where the process may (root,
    # or an rtprio limit: doc/realtime.md), else a warning; 0: normal scheduling. cpu: pin it (-1: any;
    # no CPU 1: said, unpinned). cpu_latency: longest CPU wake-up latency while ik_node runs (us,
    # machine-wide; 0: idle CPUs poll and stay busy, for a dedicated controller; -1: the kernel's).
    realtime:
      priority: 50
      cpu: 1
      cpu_latency: -1

/**/fk_node:
  ros__parameters:
    frame_id: fsp_base
    method: hybrid              # hybrid | newton | lm | bp
    model_path: ""              # empty: train at start-up, cache under $ROS_HOME/fsp_ros/fk_models
    training:
      samples: 2000
      hidden: 30
      epochs: 1000
      seed: 0
    tolerance: 1.0e-12          # m, leg residual of a converged solve
    network_tolerance: 1.0e-4   # m, accepted residual of the network alone (lm, bp)
    max_iterations: 30
    stale_timeout: 1.0          # s without leg_length_feedback -> status STALE
    publish_rate: 250.0         # Hz, estimated_pose from the newest feedback at most this often; 0: every feedback
    platform_source: topic      # topic (follow platform_description from ik_node) | parameters
    platform_source_node: ik_node  # the only publisher of platform_description followed (relative or /absolute)
    diagnostics_period: 1.0
    warn_throttle: 1.0
    executor: events
    realtime:                   # as ik_node's; 0 / -1: off
      priority: 0
      cpu: -1
      cpu_latency: -1

/**/load_simulator:
  ros__parameters:
    frame_id: fsp_base
    # The profile is evaluated at publish_rate; load_wrench is published on a tick when it changed by more
    # than wrench_deadband since the last one published, else again at hold_rate (a keep-alive: keep it
    # above 1 / ik_node's wrench_timeout, 2 Hz). 1e-4 N or N m moves the platform by < 0.3 pm.
    # While the load is steady the 1 kHz tick pauses and only the hold_rate tick runs.
    publish_rate: 1000.0        # Hz, the profile's tick: a changing load reaches ik_node within 1 ms
    wrench_deadband: 1.0e-4     # N, N m
    hold_rate: 10.0             # Hz
    feedback_rate: 100.0        # Hz: the sensor stream's rate, or the highest re-publishing rate without it
    feedback_stream: false      # true: a sensor stream stamped with sampling times; false: each command answered at once
    noise_std: 0.0              # m, leg-length sensor noise
    noise_seed: 0               # the plant's only random draw
    # How the plant differs from the model above; all off (config/realistic_plant.yaml sets a mismatch).
    plant:
      stiffness_scale: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]  # true stack stiffness / k, per leg
      mass_offset: 0.0          # kg, true payload minus load.mass
      com_offset: [0.0, 0.0, 0.0]  # m, true centre of mass minus load.com, fsp_platform
      hysteresis:
        fraction: 0.0           # widest loop gap / free stroke n d33 (V_max - V_min)
        operators: 10           # Prandtl-Ishlinskii play operators
        threshold_span: 0.25    # largest play threshold / (V_max - V_min), at most 0.25
      actuator_time_constant: 0.0  # s, first-order lag of each leg (needs feedback_stream)
      feedback_latency: 0.0     # s, sample to message (needs feedback_stream)
      sensor_resolution: 0.0    # m, quantum of the sensor's output
      step_rate: 1000.0         # Hz, the step that delivers delayed samples (only with a latency)
    profile:
      kind: nominal             # nominal | step | sine | shock | mass_change
      direction: [0.0, 0.0, -1.0]
      step_force: 200.0         # N
      step_time: 1.0            # s
      sine_amplitude: 150.0     # N
      sine_frequency: 1.0       # Hz
      shock_force: 300.0        # N
      shock_interval: 0.5       # s
      shock_duration: 0.02      # s
      seed: 0
      mass_change: 20.0         # kg
      mass_change_time: 1.0     # s
      application_point: [0.0, 0.0, 0.0]  # m, in fsp_platform
    diagnostics_period: 1.0
    warn_throttle: 1.0
    executor: events
    realtime:                   # as ik_node's; 0 / -1: off
      priority: 0
      cpu: -1
      cpu_latency: -1

/**/saturation_monitor:
  ros__parameters:
    warn_fraction: 0.9
    sample_rate: 50.0           # Hz, the newest voltages and leg lengths are taken at this rate
    stale_timeout: 1.0          # s
    platform_source: topic      # topic (follow platform_description from ik_node) | parameters
    platform_source_node: ik_node  # the only publisher of platform_description followed (relative or /absolute)
    diagnostics_period: 0.5     # s, the monitor's publishing period
    warn_throttle: 1.0
    executor: events
    realtime:                   # as ik_node's; 0 / -1: off
      priority: 0
      cpu: -1
      cpu_latency: -1

/**/platform_visualizer:
  ros__parameters:
    frame_id: fsp_base
    marker_rate: 30.0           # Hz, platform_markers
    force_scale: 5.0e-4         # m of force arrow per N of axial force
    axis_length: 0.05           # m, axes of the target, setpoint and estimate frames
    monitor_node: saturation_monitor  # whose per-leg statuses colour the legs (relative or /absolute)
    stale_timeout: 2.0          # s, older leg levels are drawn STALE (grey)
    platform_source: topic      # topic (follow platform_description from ik_node) | parameters
    platform_source_node: ik_node  # the only publisher of platform_description followed (relative or /absolute)
    diagnostics_period: 1.0
    warn_throttle: 1.0
    executor: events
    realtime:                   # as ik_node's; 0 / -1: off
      priority: 0
      cpu: -1
      cpu_latency: -1

/**:
  ros__parameters:
    # The tool frame in fsp_platform, [x, y, z, roll, pitch, yaw] (m, rad): targets, setpoints and FK
    # estimates are its poses, and rotations turn about its origin. ik_node, fk_node and
    # platform_visualizer read this one value (read-only: restart the three to change it).
    frames:
      tool: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    # The former name of frames.tool[0:3], kept as an alias: a non-zero value is the tool's origin when
    # frames.tool[0:3] is zero; both non-zero is refused at start-up.
    motion:
      pivot: [0.0, 0.0, 0.0]
    geometry:
      base_hinges: [
        0.148540210, -0.020875965, 0.0,
        0.148540210, 0.020875965, 0.0,
        -0.056190989, 0.139077578, 0.0,
        -0.092349221, 0.118201613, 0.0,
        -0.092349221, -0.118201613, 0.0,
        -0.056190989, -0.139077578, 0.0]
      platform_hinges: [
        0.066588167, -0.074605738, 0.0,
        0.066588167, 0.074605738, 0.0,
        0.031316381, 0.094969913, 0.0,
        -0.097904547, 0.020364175, 0.0,
        -0.097904547, -0.020364175, 0.0,
        0.031316381, -0.094969913, 0.0]
      home_height: 0.270
    leg:
      min_length: 0.200
      max_length: 0.380
      max_velocity: 0.01        # m/s, fastest commanded leg-length rate (motion planning)
    load:
      mass: 50.0
      gravity: 9.8
      com: [0.0, 0.0, 0.0]
    pzt:
      # k = E A / t = 2.262e9 N/m, so F_max = k n d33 V_max = 169.65 N (the paper's limit).
      elastic_modulus: 5.655e+10
      area: 4.0e-5
      thickness: 1.0e-3
      d33: 5.0e-10
      layers: 1
      max_voltage: 150.0
      min_voltage: 0.0
    # Pose boxes about home for sampling and test sets: +- position (m), +- each angle (rad).
    workspace:
      nominal:
        position: 0.020
        angle: 0.0872664626  # 5 deg
      near_boundary:
        position: 0.030
        angle: 0.1396263402  # 8 deg
      out_of_range:
        position: 0.040
        angle: 0.2094395102  # 12 deg
