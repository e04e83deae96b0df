experiment: paper_directed
seed: 0
name: directed
platoon:
  n: 10
risk:
  c: null
  eps_collision: null
  a: null
  h: null
  eps_detachment: null
graph:
  kind: random
  k: 1.0
  p: 0.3
  weight:
  - 0.5
  - 1.5
  cycle_p: 2
  gamma: 0.5
  file: null
  order: null
  scale: 1.0
output:
  figures: true
  graphml: true
params:
  sizes:
  - 10
  - 50
  n_grid:
  - 5
  - 10
  - 20
  - 30
  - 40
  - 50
  k: 1.0
  beta: 0.5
  g: 1.0
  tau: 0.1
  d: 5.0
  c: 1.5
  eps: 0.05
  design_sizes:
  - 10
  - 50
  design_iter: 40
  sim_n: 5
  sim_tau: 0.2
  sim_dt: 0.02
  sim_paths: 10000
  sim_t_end: 25.0
  seed: 0
  quick_overrides:
    sizes:
    - 10
    n_grid:
    - 5
    - 10
    design_sizes:
    - 10
    design_iter: 10
    sim_paths: 2000
    sim_t_end: 20.0
provenance:
  riskdesign_version: 0.1.0
  python: 3.11.7
  config_hash: 2e9f2410126caf82
  started_utc: '2026-12-18T08:03:42Z'
