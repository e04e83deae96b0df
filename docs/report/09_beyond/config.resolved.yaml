experiment: paper_beyond
seed: 0
name: beyond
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
  n: 10
  g: 1.5
  tau: 0.1
  d: 0.5
  beta: 2.2
  c: 1.5
  eps: 0.05
  path_g: 0.5
  n_starts: 2
  mc_paths: 128
  mc_t_end: 300.0
  mc_dt: 0.01
  seed: 0
  quick_overrides:
    n_starts: 1
    mc_paths: 8
    mc_t_end: 40.0
provenance:
  riskdesign_version: 0.1.0
  python: 3.11.7
  config_hash: 32ef53bd13f066c4
  started_utc: '2026-12-18T08:03:12Z'
