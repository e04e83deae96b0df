experiment: paper_rational
seed: 0
name: rational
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
  s2_grid: 33
  s1_grid: 200
  quick_overrides:
    s2_grid: 9
    s1_grid: 60
provenance:
  riskdesign_version: 0.1.0
  python: 3.11.7
  config_hash: 93a87091417da062
  started_utc: '2026-12-18T08:02:15Z'
