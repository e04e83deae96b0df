experiment: paper_example2
seed: 0
name: example2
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
  eps_c: 0.05
  a: 2.0
  h: 3.0
  eps_d: 0.1
  k_star: 1.111
  b_values:
  - 0.0
  - 0.01
  - 0.02
  - 0.05
  - 0.1
  - 0.15
  - 0.2
  - 0.25
  - 0.3
  seeds: 20
  seed: 0
  quick_overrides:
    b_values:
    - 0.0
    - 0.05
    - 0.2
    seeds: 5
provenance:
  riskdesign_version: 0.1.0
  python: 3.11.7
  config_hash: 89fc4598515124fd
  started_utc: '2026-12-18T08:03:06Z'
