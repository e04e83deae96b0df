experiment: paper_example3
seed: 0
name: example3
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
  n: 50
  k0: 1.5
  g: 0.8
  beta: 1.0
  d: 1.0
  c: 1.5
  tau: 0.18
  eps: 0.05
  gamma_min: 0.0
  gamma_max: 1.5
  gamma_step: 0.01
  gamma_panels:
  - 0.38
  - 0.4
  - 0.45
  - 0.5
  - 0.6
  - 0.7
  - 0.8
  - 0.85
  - 0.9
  - 0.95
  - 1.0
  quick_overrides:
    gamma_step: 0.05
    gamma_panels:
    - 0.4
    - 0.6
    - 0.85
    - 1.0
provenance:
  riskdesign_version: 0.1.0
  python: 3.11.7
  config_hash: 8bc6c0db096f85c5
  started_utc: '2026-12-18T08:03:08Z'
