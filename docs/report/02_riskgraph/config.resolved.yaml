experiment: paper_riskgraph
seed: 0
name: riskgraph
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
  d: 1.0
  c: 1.5
  eps: 0.05
  a: 2.0
  h: 1.0
  samples: 2000000
  seed: 0
  quick_overrides:
    samples: 200000
provenance:
  riskdesign_version: 0.1.0
  python: 3.11.7
  config_hash: 2106c891c094e95d
  started_utc: '2026-12-18T08:02:14Z'
