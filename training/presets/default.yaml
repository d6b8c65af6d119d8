# Defaults of the data commands (thermal-piml generate / reference / dataset).
# Options given on the command line win; --quick applies quick.yaml on top of this file.
generate:
  orbits: 47            # orbit k at beta = beta_max * k / (orbits - 1): an odd count puts
                        # both ends (beta 0 and 90) in the even, training orbits
  beta_max: 90.0        # deg
  cadence: 60.0         # s between records (adjusted so an orbit is a whole number of records)
  out: data/bags
  storage: mcap         # or sqlite3
  tol: 0.05             # K, periodic steady state: max |T(t0 + orbit) - T(t0)|
reference:
  orbits: 47
  beta_max: 90.0
  cadence: 60.0         # s between sample rows (each followed by a row one horizon later)
  out: data/td
  unit: C               # temperature unit of the synthetic TD-format CSVs
  refine: 2             # reference mesh: 2 x finer per dimension than the dense mesh
  rtol: 1.0e-6          # BDF relative tolerance
  atol: 1.0e-4          # BDF absolute tolerance, K
  load_resolution: 1.0  # deg between load-table angles (plus the eclipse edges)
  tol: 0.05             # K, periodic steady state
dataset:
  bags: data/bags
  td: data/td
  out: data/dataset.npz
  cadence: 60.0         # s between samples
  topics: generate      # topic set of the bags (presets/topics.yaml): generate | node
  max_gap: 900.0        # s, largest gap between two messages a sample is interpolated across
                        # (temperatures, loads) or an orbit state is held over
