experiment: paper_limits
seed: 0
name: limits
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
  beta: 2.2
  d: 0.5
  c: 1.5
  eps: 0.05
  graphs: 300
  seed: 0
  family_points: 120
  quick_overrides:
    graphs: 40
    family_points: 40
provenance:
  riskdesign_version: 0.1.0
  python: 3.11.7
  config_hash: 72d612213110a584
  started_utc: '2026-12-18T08:02:36Z'
