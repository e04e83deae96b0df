# Beyond the paper (issue 13): directed platoons through the delay H2 engine -- sigma_i along PF, BD, TPF and a
# designed directed graph (n = 10, 50), the worst-case risk table, how max sigma grows with n (string stability),
# with and without delay; checks: BD = Theorem 2, tau = 0 = control.lyap, a PF simulation, design <= references.
experiment: paper_directed
name: directed
params:
  sizes: [10, 50]
  n_grid: [5, 10, 20, 30, 40, 50]
  k: 1.0
  beta: 0.5
  g: 1.0
  tau: 0.1
  d: 5.0
  c: 1.5
  eps: 0.05
  design_sizes: [10, 50]
  design_iter: 40
  sim_n: 5
  sim_tau: 0.2
  sim_dt: 0.02
  sim_paths: 10000
  sim_t_end: 25.0
  seed: 0
  quick_overrides:          # one compiled structure per size: n = 5 and 10 only
    sizes: [10]
    n_grid: [5, 10]
    design_sizes: [10]
    design_iter: 10
    sim_paths: 2000
    sim_t_end: 20.0
