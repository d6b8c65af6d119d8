# Parameters of the thermal_estimator node (thermal_piml_ros), standard ROS 2 layout.
#   python -m thermal_piml_ros.node.estimator_node --ros-args --params-file config/thermal_estimator.yaml
#   ros2 run thermal_piml_ros thermal_estimator --ros-args --params-file <share>/config/thermal_estimator.yaml
# Keyed /** (every node, any namespace, any node name), so the file still applies under
# -r __ns:=/sat1 or a renamed node (-r __node:=...); a plain `thermal_estimator:` key
# matches /thermal_estimator only. /**/thermal_estimator: would limit it to nodes named
# thermal_estimator in any namespace. Do not set one name under both keys: rcl merges the
# files key by key, so the key order decides, not the file order. -p after it wins.
# Every parameter is described in docs/ros_node.md (and by `ros2 param describe`).
# Out-of-range values stop the node at start with a message naming them; names the node
# does not know (other nodes' parameters in a shared file) are ignored with one warning.
# Relative paths are looked up in the working directory, then the package share directory.
/**:
  ros__parameters:
    spacecraft_file: config/spacecraft.yaml

    # ---------------------------------------------------------------- models
    default_model: piml-a          # service requests with model = ""
    fallback_model: lf             # answers for a learned model whose checkpoint is missing/corrupt
    estimator_model: hf            # propagates the published estimate
    checkpoints:
      piml_a: models/piml_a.pt
      piml_as: models/piml_as.pt
      ann: models/ann_python.pt    # models/ann_td.pt: ANN trained on the synthetic TD-format data

    frame_id: base_link            # TF frame of ~/thermal_state (REP-105 body frame)

    # ---------------------------------------------------------------- rates, horizon, inputs
    publish_rate_hz: 10.0          # ~/thermal_state and estimator update
    diagnostics_rate_hz: 1.0       # /diagnostics
    default_horizon_s: 50.0        # service requests with horizon_s = 0
    input_timeout_s: 5.0           # older loads give way to orbit-derived loads; WARN when stale
    initial_temperature_k: 290.0   # uniform initial estimate, within the physical bounds
                                   # (2.7 .. 764.0 K for the shipped spacecraft)

    # ---------------------------------------------------------------- estimator tuning
    estimator:
      process_noise_k2_per_s: 0.05
      initial_variance_k2: 25.0
      measurement_variance_k2: 0.25  # used when a Temperature message has variance 0
      correlation_length_m: 0.15     # spread of a correction over the same surface
      innovation_gate_sigma: 5.0     # refuse readings > 5 sigma off the estimate (0: accept all)
      reacquire_count: 5             # ...unless this many in a row agree (0: never)
      max_gap_s: 600.0               # longer clock jumps re-anchor the estimate
      max_clock_skew_s: 0.5          # inputs stamped later than this ahead of the clock: refused
      max_delay_s: 5.0               # late inputs up to this old are applied at their stamp

    # ---------------------------------------------------------------- sensor table
    # header.frame_id of a sensor_msgs/Temperature reading -> surface and dense node
    # (docs/ros_node.md, "Sensor table"); frames not listed may be '<surface>/<index>'.
    # sensors:
    #   names: [tc_bench_01, tc_panel_03]
    #   tc_bench_01: {surface: optical_bench, index: 12}
    #   tc_panel_03: {surface: main_1, position_m: [0.5, 0.1, -0.2]}

    # ---------------------------------------------------------------- serving (docs/ros_node.md)
    service:
      workers: 0                   # request-pool threads; 0: one per core
      max_pending: 64              # queued requests beyond this are refused as busy
      max_batch: 1                 # >1: piml requests of one padding bucket solved together
      batch_gather_s: 0.0          # wait this long for more requests of a batch, s
      max_compute_s: 2.0           # refuse requests estimated to cost more, s (0: no budget)
    orbit_loads:
      beta_step_deg: 2.0           # beta grid of orbit loads (interpolated in between)
      cache_mb: 512.0              # memory cap of the loads tables (the 2-deg grid: 437 MB)

    # ---------------------------------------------------------------- spacecraft overrides
    # Material properties (the paper's table) and node limits; they override the
    # spacecraft file. Values equal to the file's leave the spacecraft unchanged.
    materials:
      main:          {emissivity: 0.82, absorptivity: 0.45, specific_heat: 896.0,
                      conductivity: 167.0, density: 2700.0, thickness: 0.01}
      optical_bench: {emissivity: 0.92, absorptivity: 0.17, specific_heat: 1100.0,
                      conductivity: 32.0, density: 1660.0, thickness: 0.002}
      protrusion:    {emissivity: 0.92, absorptivity: 0.17, specific_heat: 1100.0,
                      conductivity: 32.0, density: 1660.0, thickness: 0.002}
      gimbal:        {emissivity: 0.92, absorptivity: 0.17, specific_heat: 502.0,
                      conductivity: 7.2, density: 4429.0, thickness: 0.002}
      solar_array:   {emissivity: 0.92, absorptivity: 0.17, specific_heat: 920.0,
                      conductivity: 1.7, density: 72.0, thickness: 0.013}
    node_limits: {min: 2, max: 10, kappa_lower: 38.0, kappa_upper: 306.0}

    # ---------------------------------------------------------------- operating limits, K
    # ERROR outside [min_k, max_k]; WARN within warn_margin_k of a limit.
    # Surfaces not listed use default_limits.
    default_limits: {min_k: 173.15, max_k: 373.15, warn_margin_k: 10.0}
    limits:
      main_1:        {min_k: 233.15, max_k: 343.15, warn_margin_k: 10.0}   # -40..+70 C
      main_2:        {min_k: 233.15, max_k: 343.15, warn_margin_k: 10.0}
      main_3:        {min_k: 233.15, max_k: 343.15, warn_margin_k: 10.0}
      main_4:        {min_k: 233.15, max_k: 343.15, warn_margin_k: 10.0}
      main_5:        {min_k: 233.15, max_k: 343.15, warn_margin_k: 10.0}
      optical_bench: {min_k: 253.15, max_k: 318.15, warn_margin_k: 5.0}    # -20..+45 C
      solar_array_1: {min_k: 153.15, max_k: 393.15, warn_margin_k: 10.0}   # -120..+120 C
      solar_array_2: {min_k: 153.15, max_k: 393.15, warn_margin_k: 10.0}
      protrusion:    {min_k: 223.15, max_k: 333.15, warn_margin_k: 10.0}   # -50..+60 C
      gimbal_1:      {min_k: 213.15, max_k: 353.15, warn_margin_k: 10.0}   # -60..+80 C
      gimbal_2:      {min_k: 213.15, max_k: 353.15, warn_margin_k: 10.0}
