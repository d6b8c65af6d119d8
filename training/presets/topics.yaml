# Topic sets of `thermal-piml dataset --bags DIR --topics NAME` ({ns}: --namespace, '' when
# none). truth: dense temperatures taken as ground truth (thermal_piml_interfaces/ThermalState);
# loads: ThermalLoads (interpolated); orbit: OrbitState (held). estimate: the node's own
# ~/thermal_state, used as truth only with --truth-from-estimate (and a warning).
# sample_times: grid (every --cadence s) or truth (on truth messages --cadence apart).
# `thermal-piml record --node NS` records every topic name of the node set.
generate:                       # bags written by `thermal-piml generate` (one orbit each)
  truth: /thermal/temperatures
  loads: /thermal/loads
  orbit: /thermal/orbit
  sample_times: truth           # on its records (loads are held per record segment)
node:                           # a recording of the running node (`thermal-piml record`)
  sample_times: grid            # every --cadence s, interpolated between messages
  truth: null                   # the node publishes no truth: give --truth-topic (a simulator's)
  estimate: '{ns}/thermal_estimator/thermal_state'
  loads: '{ns}/thermal_estimator/thermal_loads'
  orbit: '{ns}/thermal_estimator/orbit_state'
  sensors: '{ns}/thermal_estimator/measured_temperatures'   # truth only via --truth-sensors
