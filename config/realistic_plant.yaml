# A plant that differs from the model in config/fsp_params.yaml the way a real piezo hexapod does.
# Load it after the main file (a later file takes precedence), e.g.
#   ros2 run fsp_ros load_simulator --ros-args --params-file fsp_params.yaml --params-file realistic_plant.yaml
# SI units: m, kg, s, Hz. Every value is a believable mismatch, not a measured one; the comment says why.
/**/load_simulator:
  ros__parameters:
    # A capacitive leg-length sensor streams at a fixed rate whether or not anything changes; 1 kHz is
    # a common digital output rate of capacitive gauge electronics, and the correction cannot be faster.
    feedback_stream: true
    feedback_rate: 1000.0
    # Capacitive sensor noise of the order of 0.5 nm RMS at a 1 kHz bandwidth over a ~100 um range.
    noise_std: 5.0e-10
    plant:
      # PZT stack stiffness is specified to about +-10-20 % between samples, and the leg's flexure hinges
      # in series soften it further: -8 % to +8 % per leg, mean a little below the model.
      stiffness_scale: [0.92, 1.05, 0.95, 1.08, 0.94, 1.03]
      # A fixture or cabling the configured 50 kg leaves out: 10 kg more, with its centre of mass
      # 5 mm off the configured one (4 mm in x, 3 mm in y).
      mass_offset: 10.0
      com_offset: [0.004, 0.003, 0.0]
      hysteresis:
        # Open-loop PZT stacks under large-signal drive show 10-15 % of their travel as hysteresis.
        fraction: 0.12
        operators: 10
        threshold_span: 0.25
      # The amplifier charging the stack's capacitance and the leg's coarse stage settle with a
      # bandwidth of ~160 Hz: tau = 1 / (2 pi 160 Hz) = 1 ms.
      actuator_time_constant: 1.0e-3
      # One sensor frame plus the digital filter and fieldbus cycle: 1 ms from sample to message.
      feedback_latency: 1.0e-3
      # A 20-bit converter over a ~100 um measuring range resolves 0.1 nm.
      sensor_resolution: 1.0e-10
      step_rate: 1000.0
