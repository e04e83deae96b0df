# A two-minute version of configs/study_scaling.yaml (n <= 20, one delay, no frontier), for a first try:
#   riskdesign run configs/study_small.yaml --out results/study_small [--workers 2]
experiment: study
name: scaling-small
seed: 0
platoon: {n: 10, g: 1.5, tau: 0.1, d: 0.5, beta: 2.0}
risk: {c: 1.5, eps_collision: 0.05}
graph: {k: 0.5}
design:
  objective: max_sigma
study:
  n: [5, 10, 20]
  tau: [0.1]
  family: [path, range, complete]
  range: 3
