# Paper reproduction: Example 3 (fig: spatialdecay): collision-risk profiles for k_ij = 1.5 exp(-gamma |i-j|).
experiment: paper_example3
name: example3
params:
  gamma_min: 0.0
  gamma_max: 1.5
  gamma_step: 0.01
  gamma_panels: [0.38, 0.4, 0.45, 0.5, 0.6, 0.7, 0.8, 0.85, 0.9, 0.95, 1.0]
  quick_overrides:   # the gamma scan stays at 0.01 (2 s): at 0.05 the stability threshold lands on 0.40,
    gamma_panels: [0.4, 0.6, 0.85, 1.0]   # where the middle risk is already 0 and the claim read 'differs'
