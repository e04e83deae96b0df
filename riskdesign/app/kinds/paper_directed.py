r"""Beyond the paper: directed platoons (PF, BD, TPF, a designed directed graph) with and without delay.

Issue 13, point 5.  The paper's Theorem 2 needs a symmetric Laplacian; this
experiment uses the delay H2 engine (:func:`riskdesign.directed_sigma`,
``docs/directed.md``) for the standard *directed* information flows and a
designed directed graph, and every claim is a check against an independent
reference, marked "beyond the paper" in its ``paper`` text:

1. **σ_i along the platoon** for n in ``sizes`` (default 10 and 50):
   predecessor following PF (k = ``k``), bidirectional BD (k forward and
   back, symmetric), two-predecessor following TPF (k/2 to each of the two
   predecessors) and the design of 4., at τ = ``tau`` and τ = 0 (figure),
   and the worst-case value-at-risk per graph (``directed_risk_table.md``).
2. **Checks of the engine on these platoons**: BD equals Theorem 2
   (:func:`riskdesign.sigma`); at τ = 0 every graph equals the Lyapunov
   equation of the exported state space (:func:`riskdesign.to_statespace`),
   solved by python-control's ``control.lyap`` (SciPy's Bartels–Stewart
   solver when python-control is not installed).
3. **How max σ grows with n** (the string-stability question) on the grid
   ``n_grid``, with and without delay; every point checked as in 2.
4. **The designed directed graph**: :func:`riskdesign.optimize` with a
   directed ``allowed`` mask (forward links to the two predecessors and the
   backward link, per-vehicle gains; ``max_sigma``), from the best of PF, BD
   and TPF; it must be no worse than PF, BD, TPF and the best uniform design
   on the same links, and stable by the full-system rightmost roots
   (:func:`riskdesign.delay_is_stable`).
5. **One PF case against a simulation**: Euler–Maruyama of the *vehicles*
   (written here with NumPy), whose sample covariance of the gaps must lie
   in the 99 % confidence interval of the exact stationary covariance of the
   discrete recursion (discrete Lyapunov equation, SciPy), and that
   covariance must converge to the engine at order dt (Richardson).

Config keys: ``sizes``, ``n_grid``, ``k``, ``beta``, ``g``, ``tau``, ``d``,
``c``, ``eps``, ``design_sizes``, ``design_iter``, ``sim_n``, ``sim_tau``,
``sim_dt``, ``sim_paths``, ``sim_t_end``, ``seed``.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg
import scipy.stats

import riskdesign as rd
from riskdesign.app.kinds.paper import Record, sections, fmt, new_figure, settings
from riskdesign.app.kinds.paper import bounded, count, positive, seed, values  # declarations

__all__ = ["run", "SECTIONS", "DEFAULTS", "check", "lyap_sigma", "simulate_vehicles", "discrete_gap_covariance"]

BEYOND = "beyond the paper: "
GRAPHS = ("PF", "BD", "TPF")
DEFAULTS = {"sizes": values([10, 50], count(10, low=3), "platoon sizes of the σ_i profiles and the risk table"),
            "n_grid": values([5, 10, 20, 30, 40, 50], count(5, low=3), "sizes of the max σ vs n curves"),
            "k": positive(1.0, "link weight (PF: k; BD: k both ways; TPF: k/2 to each predecessor)"),
            "beta": positive(0.5, "position gain β"), "g": positive(1.0, "noise intensity g"),
            "tau": positive(0.1, "the delay τ > 0 (compared with τ = 0)"),
            "d": positive(5.0, "target gap d (m)"), "c": bounded(1.5, 1.0, None, doc="collision zone d/c"),
            "eps": bounded(0.05, 0.0, 0.5, low_open=True, high_open=True, doc="risk level ε"),
            "design_sizes": values([10, 50], count(10, low=3), "sizes of the designed directed graph"),
            "design_iter": count(40, doc="projected-gradient iterations of the design"),
            "sim_n": count(5, low=3, doc="vehicles of the simulated PF case"),
            "sim_tau": positive(0.2, "delay of the simulated PF case"),
            "sim_dt": positive(0.02, "Euler–Maruyama step (must divide sim_tau)"),
            "sim_paths": count(10_000, low=100, doc="simulated paths"),
            "sim_t_end": positive(25.0, "simulated time per path (from rest)"), "seed": seed(0)}
LEVEL = 0.99


def check(config) -> None:
    """Cross-field rules, before anything runs: ``sim_dt`` divides ``sim_tau``; designs on profiled sizes.

    Examples
    --------
    >>> check({"params": {"sim_tau": 0.2, "sim_dt": 0.03}})
    Traceback (most recent call last):
    ...
    riskdesign.errors.ConfigError: params.sim_dt: expected a step that divides sim_tau = 0.2, got 0.03
    """
    from riskdesign.errors import ConfigError

    params = config["params"]
    get = lambda key: params.get(key, DEFAULTS[key].default)  # noqa: E731
    tau, dt = get("sim_tau"), get("sim_dt")
    m = tau / dt
    if dt > tau or abs(m - round(m)) > 1e-9 * m:
        raise ConfigError(f"params.sim_dt: expected a step that divides sim_tau = {tau!r}, got {dt!r}")
    missing = [n for n in get("design_sizes") if n not in get("sizes")]
    if missing:
        raise ConfigError(f"params.design_sizes: expected sizes that are also in params.sizes, got {missing!r}")


# ------------------------------------------------------------------ graphs
def _graphs(n, k):
    """Weight matrices (vehicle i uses j) of PF, BD and TPF."""
    from riskdesign.model.directed import as_directed_weights as as_w

    return {"PF": np.asarray(as_w(rd.topologies.pf(n, k))), "BD": np.asarray(as_w(rd.topologies.bd(n, k, k))),
            "TPF": np.asarray(as_w(rd.topologies.tpf(n, k / 2, k / 2)))}


def _allowed(n):
    """Design links: vehicle i uses i + 1, i + 2 (forward) and i - 1 (backward)."""
    a = np.zeros((n, n), dtype=bool)
    for i in range(n):
        for j in (i + 1, i + 2, i - 1):
            if 0 <= j < n:
                a[i, j] = True
    return a


def _sigma(w, p, tau, beta=None):
    return np.asarray(rd.directed_sigma(w, g=p["g"], tau=tau, beta=p["beta"] if beta is None else beta))


# ------------------------------------------------------------------ independent references
def lyap_sigma(weights, *, g, beta):
    """σ at τ = 0 by the Lyapunov equation of ``rd.to_statespace(...)``: python-control's ``control.lyap``.

    Without python-control (an optional dependency: a plain ``pip install
    riskdesign`` has no ``control``) SciPy's Bartels–Stewart
    ``solve_continuous_lyapunov`` solves the same equation; :func:`lyap_solver`
    names the one used.

    Examples
    --------
    >>> import numpy as np, riskdesign as rd
    >>> w = rd.topologies.pf(4, 1.0)
    >>> s = np.asarray(rd.directed_sigma(w, g=1.0, tau=0.0, beta=0.5))
    >>> bool(np.allclose(lyap_sigma(w, g=1.0, beta=0.5), s, rtol=1e-10))
    True
    """
    ss = rd.to_statespace(weights, g=g, tau=0.0, beta=beta)
    a = np.asarray(ss.A0) + np.asarray(ss.A1)   # τ = 0: the delayed term acts at once
    b, c = np.asarray(ss.B), np.asarray(ss.C)
    if lyap_solver() == "control.lyap":
        import control

        x = control.lyap(a, b @ b.T)
    else:
        x = scipy.linalg.solve_continuous_lyapunov(a, -b @ b.T)
    return np.sqrt(np.diag(c @ x @ c.T))


def lyap_solver() -> str:
    """``"control.lyap"`` when python-control is installed, else ``"scipy.linalg.solve_continuous_lyapunov"``."""
    import importlib.util

    return "control.lyap" if importlib.util.find_spec("control") else "scipy.linalg.solve_continuous_lyapunov"


def _gap_system(weights, beta, g):
    """(A0, A1, B) of the gap system by L_g = D L D^+ (NumPy; independent of riskdesign.model.directed)."""
    w = np.asarray(weights, float)
    n = w.shape[0]
    lap = np.diag(w.sum(1)) - w
    diff = np.diff(np.eye(n), axis=0)
    kv = diff @ lap @ np.linalg.pinv(diff)
    kp = diff @ np.diag(np.broadcast_to(beta, (n,))) @ lap @ np.linalg.pinv(diff)
    m = n - 1
    z, eye = np.zeros((m, m)), np.eye(m)
    return (np.block([[z, eye], [z, z]]), np.block([[z, z], [-kp, -kv]]),
            np.vstack([np.zeros((m, n)), g * diff]))


def discrete_gap_covariance(weights, *, beta, g, tau, dt):
    """Exact stationary gap covariance of X_{k+1} = X_k + dt (A0 X_k + A1 X_{k-m}) + √dt B η_k (SciPy)."""
    a0, a1, b = _gap_system(weights, beta, g)
    n, m = a0.shape[0], int(round(tau / dt))
    size = n * (m + 1)
    phi = np.zeros((size, size))
    phi[:n, :n] = np.eye(n) + dt * a0
    phi[:n, m * n:] += dt * a1
    phi[n:, :-n] = np.eye(m * n)
    gamma = np.zeros((size, b.shape[1]))
    gamma[:n] = math.sqrt(dt) * b
    cov = scipy.linalg.solve_discrete_lyapunov(phi, gamma @ gamma.T)
    gaps = n // 2
    return cov[:gaps, :gaps]


def simulate_vehicles(weights, *, beta, g, tau, dt, steps, paths, seed):
    """Euler–Maruyama of the vehicles x' = v, v' = u(t − τ) + g ξ (NumPy); the final gaps (paths, n − 1).

    u_i = Σ_j k_ij [(v_j − v_i) + β (e_j − e_i)], e_i = x_i − i d, from rest.
    """
    rng = np.random.default_rng(seed)
    w = np.asarray(weights, float)
    n = w.shape[0]
    degree = w.sum(1)
    lag = int(round(tau / dt))
    e, v = np.zeros((paths, n)), np.zeros((paths, n))
    history = [np.zeros((paths, n)) for _ in range(lag)]
    for _ in range(steps):
        u = beta * (e @ w.T - degree * e) + (v @ w.T - degree * v)
        history.append(u)
        delayed = history.pop(0)
        e, v = e + dt * v, v + dt * delayed + g * math.sqrt(dt) * rng.standard_normal((paths, n))
    return np.diff(e, axis=1)


# ------------------------------------------------------------------ 4. design (first: its σ enter the profiles)
def _design(rec, p):
    out = {}
    for n in p["design_sizes"]:
        graphs = _graphs(n, p["k"])
        start_name = min(GRAPHS, key=lambda name: float(np.max(_sigma(graphs[name], p, p["tau"]))))
        res = rd.optimize(graphs[start_name], g=p["g"], tau=p["tau"], d=p["d"], beta0=np.full(n, p["beta"]),
                          allowed=_allowed(n), objective="max_collision",
                          collision=rd.Collision(c=p["c"], eps=p["eps"]),
                          options=rd.DesignOptions(max_iter=int(p["design_iter"]), tol=1e-6))
        out[n] = (res, start_name)
    return out


def _design_claim(rec, p, designs, profiles):
    rows, ok = [], True
    for n, (res, start) in designs.items():
        ss = rd.to_statespace(res.weights, g=p["g"], tau=p["tau"], beta=res.beta)
        certified = bool(rd.delay_is_stable(ss.A0, ss.A1, p["tau"]))
        again = _sigma(res.weights, p, p["tau"], res.beta)
        others = {name: float(np.max(profiles[(n, name, p["tau"])])) for name in GRAPHS}
        best_other = min(min(others.values()), res.uniform_objective)
        mine = float(np.max(again))
        ok &= certified and res.stable and mine <= best_other * (1 + 1e-12) and \
            bool(np.allclose(again, res.sigma, rtol=1e-10, atol=0))
        rows.append(f"n = {n}: max σ {fmt(mine)} (PF {fmt(others['PF'])}, BD {fmt(others['BD'])}, TPF "
                    f"{fmt(others['TPF'])}, best uniform {fmt(res.uniform_objective)}; start {start}), "
                    f"{res.n_edges}/{res.n_allowed} links used, β in [{res.beta.min():.3g}, {res.beta.max():.3g}], "
                    f"KKT {res.kkt_residual:.1e} after {res.n_iter} iterations ({res.stop_reason}), rightmost root "
                    f"{res.abscissa:.3g}, certified {certified}")
    rec.data.update(design={str(n): dict(weights=res.weights, beta=res.beta, sigma=res.sigma,
                                         kkt=res.kkt_residual, converged=res.converged, start=start,
                                         abscissa=res.abscissa, uniform=res.uniform_objective)
                            for n, (res, start) in designs.items()})
    rec.claim("Beyond: designed directed graph",
              BEYOND + "a risk-aware directed graph (links to the two predecessors and the follower, per-vehicle "
              "gains) is no worse than PF, BD, TPF and the best uniform design",
              "; ".join(rows),
              f"rd.optimize with a directed allowed mask (dispatches to the delay-engine design), objective "
              f"max_collision (c = {p['c']:g}, ε = {p['eps']:g}; same minimiser as max σ), τ = {p['tau']:g}, "
              f"{p['design_iter']} iterations at most; checks: σ recomputed by rd.directed_sigma, max σ ≤ every "
              "reference graph's, stability by rd.delay_is_stable (spectral discretisation of the full system)",
              ok, "the design is a KKT point or the best iterate after design_iter iterations (the KKT "
              "residual is reported), not a certified global optimum; it may use weights up to 8 k and gains up "
              "to 8 β (the default bounds), so part of its advantage over the fixed-gain graphs is larger gains")


# ------------------------------------------------------------------ 1.-3. profiles, checks, growth
def _profiles(p, designs):
    """σ vectors keyed (n, graph, τ) for n in sizes ∪ n_grid, graphs PF/BD/TPF (+ 'design' at design sizes)."""
    out = {}
    for n in sorted(set(p["sizes"]) | set(p["n_grid"])):
        graphs = _graphs(n, p["k"])
        for tau in (0.0, p["tau"]):
            for name, w in graphs.items():
                out[(n, name, tau)] = _sigma(w, p, tau)
            if n in designs:
                res = designs[n][0]
                out[(n, "design", tau)] = _sigma(res.weights, p, tau, res.beta)
    return out


def _engine_checks(rec, p, profiles, designs):
    bd_err, lyap_err, count_lyap = 0.0, 0.0, 0
    for (n, name, tau), s in profiles.items():
        if name == "BD":
            sym = rd.topologies.path(n, p["k"])
            ref = np.asarray(rd.sigma(sym, g=p["g"], tau=tau, beta=p["beta"]))
            bd_err = max(bd_err, float(np.max(np.abs(s / ref - 1))))
        if tau == 0.0:
            w = designs[n][0].weights if name == "design" else _graphs(n, p["k"])[name]
            beta = designs[n][0].beta if name == "design" else p["beta"]
            ref = lyap_sigma(w, g=p["g"], beta=beta)
            lyap_err = max(lyap_err, float(np.max(np.abs(s / ref - 1))))
            count_lyap += 1
    rec.data.update(bd_theorem2_rel_err=bd_err, tau0_lyap_rel_err=lyap_err)
    sizes = sorted({n for n, _, _ in profiles})
    rec.claim("Beyond: BD equals Theorem 2",
              BEYOND + "for a symmetric (bidirectional) graph the directed-platoon engine equals Theorem 2",
              f"max |σ_engine/σ_Thm2 − 1| = {bd_err:.1e} over n ∈ {sizes}, τ ∈ {{0, {p['tau']:g}}}",
              "rd.directed_sigma(topologies.bd(n, k, k)) (frequency quadrature of the full gap system) against "
              "rd.sigma(topologies.path(n, k)) (Theorem 2: Laplacian modes and Lemma 1)", bd_err < 1e-9)
    solver = lyap_solver()
    rec.claim("Beyond: τ = 0 equals the Lyapunov equation",
              BEYOND + "without delay the engine equals the Lyapunov equation of the exported state space",
              f"max |σ_engine/σ_lyap − 1| = {lyap_err:.1e} over {count_lyap} platoons (PF, BD, TPF, design; "
              f"n ∈ {sizes})",
              f"{solver} (A X + X Aᵀ + B Bᵀ = 0, A = A0 + A1) on rd.to_statespace(..., tau=0), σ_i = "
              "√(C X Cᵀ)_ii", lyap_err < 1e-8,
              "PF with equal gains has an (n−1)-fold defective root; the Bartels–Stewart solve "
              "stays accurate at these sizes")


def _profile_figure_and_table(rec, p, profiles, designs):
    coll = rd.Collision(c=p["c"], eps=p["eps"])
    lines = ["Worst-case collision value-at-risk (Theorem 3 with the engine's σ) and max σ, beyond the paper.", "",
             "| n | graph | τ | max σ | worst pair | worst R_c | mean R_c |", "|---|---|---|---|---|---|---|"]
    table = []
    for n in p["sizes"]:
        for name in GRAPHS + (("design",) if n in designs else ()):
            for tau in (0.0, p["tau"]):
                s = profiles[(n, name, tau)]
                risk = np.asarray(coll.risk(s, d=p["d"]))
                worst = int(np.argmax(s))
                lines.append(f"| {n} | {name} | {tau:g} | {fmt(np.max(s))} | ({worst + 1}, {worst + 2}) | "
                             f"{fmt(np.max(risk))} | {fmt(np.mean(risk))} |")
                table.append(dict(n=n, graph=name, tau=tau, max_sigma=float(np.max(s)), max_risk=float(np.max(risk))))
    (rec.out_dir / "directed_risk_table.md").write_text("\n".join(lines) + "\n", encoding="utf-8")
    rec.data["risk_table"] = table
    fig, axes = new_figure(ncols=len(p["sizes"]), width=4.6)
    colors = {"PF": "C3", "BD": "C0", "TPF": "C2", "design": "k"}
    for ax, n in zip(axes[0], p["sizes"]):
        for name in GRAPHS + (("design",) if n in designs else ()):
            for tau, ls in ((p["tau"], "-"), (0.0, "--")):
                s = profiles[(n, name, tau)]
                ax.semilogy(np.arange(1, n), s, ls, color=colors[name], lw=1.2,
                            label=f"{name}, τ = {tau:g}")
        ax.set(xlabel="gap i (between vehicles i and i + 1; i = 1 is the rear)", ylabel="σ_i",
               title=f"n = {n}")
        ax.legend(fontsize=6, ncol=2)
    rec.figure(fig, "directed_profiles", "beyond: σ_i along directed platoons",
               f"Beyond the paper: gap standard deviations σ_i along the platoon for predecessor following (PF, k = "
               f"{p['k']:g}), bidirectional (BD), two-predecessor following (TPF, k/2 each) and the designed "
               f"directed graph, τ = {p['tau']:g} (solid) and τ = 0 (dashed); β = {p['beta']:g}, g = {p['g']:g}; "
               "vehicle n is the leader, gap 1 the rear.")


def _growth(rec, p, profiles):
    grid = sorted(p["n_grid"])
    curves = {(name, tau): np.array([float(np.max(profiles[(n, name, tau)])) for n in grid])
              for name in GRAPHS for tau in (0.0, p["tau"])}
    rates = {key: float(np.exp(np.polyfit(grid[-3:], np.log(v[-3:]), 1)[0])) for key, v in curves.items()}
    slopes = {key: float(np.polyfit(np.log(grid[-3:]), np.log(v[-3:]), 1)[0]) for key, v in curves.items()}
    rec.data.update(growth_n=grid, growth={f"{name} tau={tau:g}": v for (name, tau), v in curves.items()},
                    growth_factor_per_vehicle={f"{name} tau={tau:g}": r for (name, tau), r in rates.items()},
                    growth_loglog_slope={f"{name} tau={tau:g}": s for (name, tau), s in slopes.items()})
    txt = []
    for name in GRAPHS:
        for tau in (0.0, p["tau"]):
            v = curves[(name, tau)]
            txt.append(f"{name} τ = {tau:g}: max σ {fmt(v[0])} (n = {grid[0]}) → {fmt(v[-1])} (n = {grid[-1]}), "
                       f"×{rates[(name, tau)]:.3f} per vehicle / slope {slopes[(name, tau)]:.2f} in log n at the end")
    finite = all(np.all(np.isfinite(v)) for v in curves.values())
    pf_geometric = rates[("PF", p["tau"])] > 1.01 and rates[("PF", 0.0)] > 1.01
    bd_sqrt = all(abs(slopes[("BD", tau)] - 0.5) < 0.1 for tau in (0.0, p["tau"])) if len(grid) >= 3 else True
    rec.claim("Beyond: max σ vs n (string stability)",
              BEYOND + "predecessor following is string unstable (max σ grows geometrically in n), bidirectional "
              "grows like √n; delay never lowers a curve",
              "; ".join(txt),
              f"rd.directed_sigma on n ∈ {grid} (every point also in the BD/Theorem 2 and τ = 0/control.lyap "
              "checks); "
              "growth factor per vehicle and log-log slope from the last three sizes",
              finite and pf_geometric and bd_sqrt and all(curves[(name, p["tau"])][-1] >= curves[(name, 0.0)][-1]
                                              for name in GRAPHS),
              "PF with k = 1, β = 0.5: the predecessor-to-follower transfer (β + s)k/(s² + ks + kβ) has peak gain "
              "> 1, so disturbances are amplified vehicle by vehicle; TPF with k/2 to each of two predecessors "
              "grows geometrically too at these gains; BD (symmetric) has σ ~ √n (Theorem 2 on a path); the √n "
              "check needs three or more sizes")
    fig, axes = new_figure(width=5.0)
    ax = axes[0, 0]
    colors = {"PF": "C3", "BD": "C0", "TPF": "C2"}
    for name in GRAPHS:
        for tau, ls in ((p["tau"], "-"), (0.0, "--")):
            ax.semilogy(grid, curves[(name, tau)], ls + "o", color=colors[name], ms=3, label=f"{name}, τ = {tau:g}")
    ax.set(xlabel="vehicles n", ylabel="max_i σ_i", title="How the worst gap grows with the platoon")
    ax.legend(fontsize=7)
    rec.figure(fig, "directed_growth", "beyond: max σ vs n (directed)",
               f"Beyond the paper: the worst gap standard deviation against the platoon size for PF, BD and TPF, "
               f"τ = {p['tau']:g} (solid) and τ = 0 (dashed), β = {p['beta']:g}, k = {p['k']:g}: the "
               "string-stability question (geometric growth of PF).")


# ------------------------------------------------------------------ 5. simulation
def _simulation(rec, p):
    n, tau, dt, paths = int(p["sim_n"]), float(p["sim_tau"]), float(p["sim_dt"]), int(p["sim_paths"])
    w = _graphs(n, p["k"])["PF"]
    engine = np.asarray(rd.directed_gap_covariance(w, g=p["g"], tau=tau, beta=p["beta"]))
    disc = {h: discrete_gap_covariance(w, beta=p["beta"], g=p["g"], tau=tau, dt=h) for h in (dt, dt / 2, dt / 4)}
    rel = lambda a, b: float(np.max(np.abs(a - b)) / np.max(np.abs(b)))  # noqa: E731
    richardson = rel(2 * disc[dt / 4] - disc[dt / 2], engine)
    bias = rel(disc[dt], engine)
    final = simulate_vehicles(w, beta=p["beta"], g=p["g"], tau=tau, dt=dt, steps=int(round(p["sim_t_end"] / dt)),
                              paths=paths, seed=int(p["seed"]))
    sample = np.cov(final, rowvar=False)
    target = disc[dt]
    sd = np.sqrt((target**2 + np.outer(np.diag(target), np.diag(target))) / (paths - 1))
    entries = (n - 1) * n // 2
    z = scipy.stats.norm.ppf(1 - (1 - LEVEL) / (2 * entries))
    inside = np.abs(sample - target) <= z * sd
    engine_inside = int(np.sum(np.triu(np.abs(sample - engine) <= z * sd)))
    ok = bool(inside.all()) and richardson < 2e-3 and richardson < 0.25 * rel(disc[dt / 4], engine)
    rec.data.update(sim_engine_cov=engine, sim_sample_cov=sample, sim_discrete_cov=target, sim_richardson=richardson,
                    sim_bias=bias)
    rec.claim("Beyond: PF vs simulation",
              BEYOND + "the engine's gap covariance of a delayed predecessor-following platoon is what a simulation "
              "of the vehicles produces",
              f"PF n = {n}, τ = {tau:g}: {int(np.sum(np.triu(inside)))}/{entries} covariance entries inside the 99 % "
              f"CI (Bonferroni) of the exact Euler–Maruyama covariance (engine itself inside for {engine_inside}/"
              f"{entries}); Euler–Maruyama bias {100 * bias:.2f}% at dt = {dt:g}, Richardson (dt/2, dt/4) vs engine "
              f"{richardson:.1e}; σ engine {np.round(np.sqrt(np.diag(engine)), 4).tolist()}, simulated "
              f"{np.round(np.sqrt(np.diag(sample)), 4).tolist()}",
              f"Euler–Maruyama of the vehicles x' = v, v' = u(t − τ) + g ξ (NumPy, {paths} paths × "
              f"{p['sim_t_end']:g} s from rest, seed {p['seed']}); exact stationary covariance of the discrete "
              "recursion by SciPy's discrete Lyapunov solver on the gap system L_g = D L D⁺ built with NumPy; "
              "normal-theory standard error of sample covariances",
              ok, "the simulation samples the discrete recursion, whose covariance differs from the continuous one "
              "by O(dt); the CI is therefore around the exact discrete covariance")


SECTIONS = sections(DEFAULTS)


def run(config: dict, out_dir, *, quick: bool = False) -> dict:
    """Directed platoons: σ_i profiles, risk table, growth with n, a designed graph, a simulation (issue 13)."""
    import time

    p = settings(config, DEFAULTS, quick)
    rec = Record(out_dir, "paper_directed")
    seconds = {}
    start = time.perf_counter()
    designs = _design(rec, p)
    seconds["design"] = round(time.perf_counter() - start, 2)
    start = time.perf_counter()
    profiles = _profiles(p, designs)
    seconds["profiles"] = round(time.perf_counter() - start, 2)
    for name, step in (("checks", lambda: _engine_checks(rec, p, profiles, designs)),
                       ("figures", lambda: _profile_figure_and_table(rec, p, profiles, designs)),
                       ("growth", lambda: _growth(rec, p, profiles)),
                       ("design_claim", lambda: _design_claim(rec, p, designs, profiles)),
                       ("simulation", lambda: _simulation(rec, p))):
        start = time.perf_counter()
        step()
        seconds[name] = round(time.perf_counter() - start, 2)
    rec.data["section_seconds"] = seconds
    return rec.write()
