# --quick: a small, coarse data set for tests and demos (generate + reference + dataset in
# well under a minute). Written under data/quick/ so it never replaces the full data set.
generate:
  orbits: 7             # beta 0, 15, ..., 90 (both ends are training orbits)
  cadence: 120.0
  out: data/quick/bags
  tol: 0.1
reference:
  orbits: 7
  cadence: 120.0
  out: data/quick/td
  rtol: 1.0e-5
  atol: 1.0e-3
  tol: 0.1
dataset:
  bags: data/quick/bags
  td: data/quick/td
  out: data/quick/dataset.npz
  cadence: 120.0
