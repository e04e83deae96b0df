# How the optimal worst-gap risk grows with the platoon size, for three link families and three delays:
# a study of 54 independent design problems (each with its own frontier chain), made to be scaled out.
#   riskdesign run configs/study_scaling.yaml --out results/scaling                    # in-process
#   riskdesign run configs/study_scaling.yaml --out results/scaling --workers 2        # 2 local processes
#   riskdesign run configs/study_scaling.yaml --out results/scaling --scheduler tcp://HOST:8786   # a cluster
# (docs/cluster.md: SLURM/PBS with dask-jobqueue).  Interrupted runs continue with --resume.
# Cost (measured on a loaded 2-core machine, 2026-12-18): per-link designs with their frontier take seconds
# (n = 50 complete: ~1 min); the common-gain points of n = 100-500 up to several minutes each, most of
# it the frontier (n = 500 path: 490 s, of it 6 s the design).  In all, hours on 2 cores: a job for a
# cluster (--scheduler), or drop n = 500 / the frontier for a first look.
experiment: study
name: scaling
seed: 0
platoon: {n: 10, g: 1.5, tau: 0.1, d: 0.5, beta: 2.0}   # Example 2's noise and gap; n and tau come from study
risk: {c: 1.5, eps_collision: 0.05}
graph: {k: 0.5}             # start weight on every allowed link (scaled into S when needed)
design:
  objective: max_sigma      # the worst gap deviation (the collision risk is reported; on long paths it is infinite)
study:
  n: [10, 20, 50, 100, 200, 500]
  tau: [0.05, 0.1, 0.15]
  family: [path, range, complete]
  range: 3                  # a V2V radio reaching three vehicles either way
  edges_max_n: 50           # above: one common gain on the family's links (and beta)
  frontier: [0.001, 0.01]   # per point: max risk + mu * Xi, warm-started from the point's design
