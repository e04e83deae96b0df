experiment: paper_rates
seed: 0
name: rates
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
  graph_seed: 0
  edge_p: 0.5
  r_points: 121
  alarm_delta: 1.0
  b_values:
  - 0.0
  - 0.05
  - 0.1
  - 0.2
  - 0.3
  seeds: 20
  mc_samples: 1000000
  path_k: 2.5
  path_g: 0.5
  mu_values:
  - 0.0
  - 0.01
  - 0.03
  - 0.1
  - 0.3
  parametrization: edges
  sim_runs: 8
  sim_paths: 64
  sim_t_end: 200.0
  sim_dt: 0.01
  seed: 0
  quick_overrides:
    r_points: 41
    b_values:
    - 0.0
    - 0.1
    - 0.3
    seeds: 5
    mc_samples: 200000
    mu_values:
    - 0.0
    - 0.1
    parametrization: scale
    sim_runs: 4
    sim_paths: 16
    sim_t_end: 60.0
provenance:
  riskdesign_version: 0.1.0
  python: 3.11.7
  config_hash: 607c56e3b5b9ec6f
  started_utc: '2026-12-18T08:03:23Z'
