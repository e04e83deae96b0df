# Evaluate the paper's optimal design of Example 2 (complete graph, k = 1.111, beta = 2.2).
#   riskdesign run configs/evaluate_example2.yaml --out results/evaluate_example2
experiment: evaluate
seed: 0
platoon: {n: 10, g: 1.5, tau: 0.1, d: 0.5, beta: 2.2}
risk: {c: 1.5, eps_collision: 0.05, a: 2, h: 3, eps_detachment: 0.1}
graph: {kind: complete, k: 1.111}
