experiment: paper_example1
seed: 0
name: example1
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
  trajectories: true
  ensemble: 40
  search: 1200
  r_max0: 6.0
  r_points: 121
  t_end: 100.0
  dt: 0.01
  seed: 0
  edge_probabilities:
  - 0.2
  - 0.3
  - 0.4
  - 0.5
  - 0.6
  - 0.7
  - 0.8
  - 0.9
  quick_overrides:
    ensemble: 20
    search: 80
    r_points: 41
    trajectories: false
provenance:
  riskdesign_version: 0.1.0
  python: 3.11.7
  config_hash: 8d14bce772933efc
  started_utc: '2026-12-18T08:02:45Z'
