# fsp_ros parameters (ROS 2 parameters file). SI units throughout: m, rad, kg, N, Pa, V, s.
#
# The `/**` section is the platform model every node shares; each node has its own section below.
# Default geometry (this project's Tables 1-2, the paper's own tables are not available): a
# symmetric 6-6 hexapod, base hinge radius 150 mm with pairs at 0/120/240 deg +- 8 deg, platform
# hinge radius 100 mm with pairs at 60/180/300 deg +- 11.75 deg, home height 270 mm. Every leg is
# 287.233 mm long at home with cos(alpha) = 0.9400 to the vertical, which is what the paper's
# mean leg figures imply (see README). Coordinates are rounded to 1 nm.
/**:
  ros__parameters:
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
