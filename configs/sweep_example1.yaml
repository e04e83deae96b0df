# Example 1 (Section IX-A): sigma_5 and the collision risk of vehicles 5-6 over a common gain r.
# With tau = 0.07 the risk is not monotone in r (infinite, minimum, infinite again).
#   riskdesign run configs/sweep_example1.yaml --out results/sweep_example1
experiment: sweep
seed: 0
platoon: {n: 10, g: 2.0, tau: 0.07, d: 1.0, beta: 0.3333333333333333}
risk: {c: 1.0, eps_collision: 0.01, a: 2, h: 1, eps_detachment: 0.05}
graph: {kind: random, p: 0.7, weight: [1.0, 1.0]}
sweep:
  parameter: scale
  values: [0.5, 0.75, 1.0, 1.25, 1.5, 1.75, 2.0, 2.1, 2.2, 2.3, 2.35, 2.4, 2.45, 2.5, 2.6]
  pair: [5, 6]
