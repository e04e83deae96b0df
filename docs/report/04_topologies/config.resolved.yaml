experiment: paper_topologies
seed: 0
name: topologies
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
  g: 1.0
  k: 0.3
  beta: 0.1
  complete_n:
  - 5
  - 10
  - 20
  - 40
  tau_max: 1.2
  tau_points: 240
  path_n: 20
  path_taus:
  - 0.0
  - 0.5
  - 1.0
  - 1.2
  cycle_n: 101
  cycle_k: 0.0211
  cycle_beta: 1.0
  cycle_tau: 0.5
  p_min: 2
  p_max: 50
  quick_overrides:
    tau_points: 60
    complete_n:
    - 5
    - 10
    - 20
    path_taus:
    - 0.0
    - 1.0
provenance:
  riskdesign_version: 0.1.0
  python: 3.11.7
  config_hash: 7f662fb2b40acef9
  started_utc: '2026-12-18T08:02:28Z'
