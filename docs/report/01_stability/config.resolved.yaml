experiment: paper_stability
seed: 0
name: stability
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
  grid: 14
  independent_minimisation: true
  quick_overrides:
    grid: 4
    independent_minimisation: false
provenance:
  riskdesign_version: 0.1.0
  python: 3.11.7
  config_hash: 5dfa90cee6e80c0c
  started_utc: '2026-12-18T08:02:07Z'
