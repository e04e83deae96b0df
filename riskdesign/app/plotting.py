r"""Figures for designs, sweeps and frontiers, drawn with matplotlib's object-oriented API.

Every figure is a :class:`matplotlib.figure.Figure` made directly, never
through :mod:`matplotlib.pyplot`: no global backend is switched and no
figure is registered with pyplot, so a notebook user's backend and open
figures are untouched (``tests/test_plotting.py``).  :func:`save_figure`
renders a PNG in memory and writes it atomically (mode 0644 under the
usual umask).

Conventions, so that a figure can go into a talk as it is:

* every axis names the quantity and its unit, in the units of the model
  (positions in m, time in s; any consistent unit system works):
  :data:`LABELS`, :data:`PARAMETER_LABELS`;
* ``+inf`` values (a pair outside the stability region, or with a risk
  beyond the paper's cut-off) are drawn as open triangles in a grey band
  above the finite data whose tick reads ``∞``, and counted in the legend;
  they are never dropped;
* vehicles are numbered 1 (rear) to n (leader), as in the paper.
"""

from __future__ import annotations

import io
import pathlib

import numpy as np

from .._io import atomic_write_bytes

__all__ = ["LABELS", "PARAMETER_LABELS", "new_axes", "save_figure", "plot_values", "plot_graph",
           "plot_risk_profile", "plot_design_profiles", "plot_convergence", "plot_frontier", "plot_sweep"]

LENGTH, TIME = "m", "s"

#: axis labels (quantity, symbol, unit) of the per-pair quantities and of Ξ
LABELS = {
    "sigma": rf"gap standard deviation $\sigma_i$ [{LENGTH}]",
    "collision": r"collision risk $\mathcal{R}^{C,i}_{\varepsilon}$ [–]",
    "detachment": rf"detachment risk $\mathcal{{R}}^{{D,i}}_{{\varepsilon}}$ [1/{LENGTH}]",
    "xi": rf"total effective resistance $\Xi = n\sum_{{j\geq2}}1/\lambda_j$ [{TIME}]",
    "pair": r"pair $i$: gap $x^{(i+1)} - x^{(i)}$ (1 = rear)",
    "weight": rf"link weight $k_{{ij}}$ [1/{TIME}]",
}

#: axis labels of the parameters a ``sweep`` can scan
PARAMETER_LABELS = {
    "beta": rf"gain $\beta$ [1/{TIME}]",
    "tau": rf"delay $\tau$ [{TIME}]",
    "g": rf"noise intensity $g$ [{LENGTH} {TIME}$^{{-3/2}}$]",
    "d": rf"target gap $d$ [{LENGTH}]",
    "scale": r"common gain $r$ (all weights $\times\,r$) [–]",
}

_INF_MARKER = dict(marker="^", ms=7, mfc="white", ls="none", mew=1.4)


def new_axes(size=(5.2, 3.6), *, ncols=1, nrows=1):
    """A new :class:`~matplotlib.figure.Figure` (constrained layout) and its axes (one, or an array)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=True)
    return axes


def _figure_of(obj):
    from matplotlib.figure import FigureBase

    return obj if isinstance(obj, FigureBase) else np.ravel(obj)[0].figure


def save_figure(obj, path, *, dpi=130) -> pathlib.Path:
    """Write the figure of ``obj`` (a Figure, an Axes or an array of Axes) as PNG, atomically.

    The PNG is rendered in memory (matplotlib's Agg canvas, chosen per call,
    not as the global backend) and written with
    :func:`riskdesign._io.atomic_write_bytes`.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> from riskdesign.app.plotting import new_axes, save_figure
    >>> ax = new_axes()
    >>> path = save_figure(ax, pathlib.Path(tempfile.mkdtemp()) / "empty.png")
    >>> path.read_bytes()[:4]
    b'\x89PNG'
    """
    path = pathlib.Path(path)
    buffer = io.BytesIO()
    _figure_of(obj).savefig(buffer, format="png", dpi=dpi)
    atomic_write_bytes(path, buffer.getvalue())
    return path


# --------------------------------------------------------------------------- values with +inf

def _infinity_band(ax, finite_min, finite_max):
    """Reserve a grey band above the finite data, ticked ``∞``; return the height of the ∞ markers."""
    low = min(0.0, finite_min)
    span = finite_max - low if finite_max > low else (abs(finite_max) or 1.0)
    edge, level, top = (finite_max + k * span for k in (0.08, 0.16, 0.24))
    ax.set_ylim(low - 0.03 * span if low < 0 or finite_min > 0 else low, top)
    ticks = [t for t in ax.get_yticks() if ax.get_ylim()[0] - 1e-12 <= t <= edge]
    ax.axhspan(edge, top, color="0.92", zorder=0, lw=0)
    ax.set_yticks([*ticks, level], [*(f"{t:g}" for t in ticks), "∞"])
    return level


def plot_values(ax, x, series: dict, *, markers="o") -> dict:
    """Draw labelled series over ``x`` on ``ax``; ``+inf`` entries go to an ∞ band, counted in the legend.

    Parameters
    ----------
    ax : matplotlib Axes
    x : array (m,)
    series : dict
        label -> values (m,); ``None`` values are skipped.
    markers : str, keyword-only
        Marker of the finite points.

    Returns
    -------
    dict
        label -> number of ``+inf`` entries.

    Examples
    --------
    >>> import numpy as np
    >>> from riskdesign.app.plotting import new_axes, plot_values
    >>> ax = new_axes()
    >>> plot_values(ax, np.arange(1, 4), {"start": [0.2, np.inf, 0.3], "design": [0.1, 0.1, 0.1]})
    {'start': 1, 'design': 0}
    >>> [t.get_text() for t in ax.get_legend().get_texts()]
    ['start (1 of 3 ∞)', 'design']
    >>> ax.get_yticklabels()[-1].get_text()
    '∞'
    """
    x = np.asarray(x, dtype=float)
    data = {label: np.asarray(v, dtype=float) for label, v in series.items() if v is not None}
    counts = {label: int(np.sum(np.isposinf(v))) for label, v in data.items()}
    lines = {}
    for label, v in data.items():
        shown = f"{label} ({counts[label]} of {v.size} ∞)" if counts[label] else label
        lines[label] = ax.plot(x, np.where(np.isfinite(v), v, np.nan), marker=markers, ms=3.5, label=shown)[0]
    if any(counts.values()):
        finite = np.concatenate([v[np.isfinite(v)] for v in data.values()])
        level = _infinity_band(ax, float(finite.min()) if finite.size else 0.0,
                               float(finite.max()) if finite.size else 1.0)
        for label, v in data.items():
            inf = np.isposinf(v)
            if inf.any():
                ax.plot(x[inf], np.full(inf.sum(), level), color=lines[label].get_color(), **_INF_MARKER)
    if data:
        ax.legend(fontsize=8)
    return counts


# --------------------------------------------------------------------------- the communication graph

def _key_numbers(w, beta, xi):
    from ..model.graph import unchecked_laplacian

    lam = np.linalg.eigvalsh(unchecked_laplacian(np.asarray(w)))
    links = int(np.count_nonzero(np.triu(w, 1)))
    parts = [f"n = {w.shape[0]}", f"{links} links"]
    if beta is not None:
        parts.append(rf"$\beta$ = {beta:.4g} 1/{TIME}")
    parts.append(rf"$\lambda_2$ = {lam[1]:.3g}, $\lambda_n$ = {lam[-1]:.3g} 1/{TIME}")
    if xi is not None and np.isfinite(xi):
        parts.append(rf"$\Xi$ = {xi:.4g} {TIME}")
    return ", ".join(parts)


def _vehicle_ticks(n):
    return [f"{i}\nrear" if i == 1 else (f"{i}\nleader" if i == n else str(i)) for i in range(1, n + 1)]


def _draw_arcs(ax, w):
    from matplotlib import colormaps
    from matplotlib.colors import Normalize
    from matplotlib.patches import FancyArrowPatch

    n = w.shape[0]
    rows, cols = np.nonzero(np.triu(w, 1))
    top = float(w[rows, cols].max()) if rows.size else 1.0
    norm, cmap = Normalize(0.0, top), colormaps["viridis_r"]
    span_max = 1
    for i, j in sorted(zip(rows, cols), key=lambda e: w[e]):  # heaviest links on top
        span = j - i
        span_max = max(span_max, span)
        ax.add_patch(FancyArrowPatch((i + 1, 0), (j + 1, 0), connectionstyle=f"arc3,rad={-0.5 if span > 1 else 0}",
                                     arrowstyle="-", linewidth=0.6 + 3.4 * w[i, j] / top,
                                     color=cmap(norm(w[i, j])), alpha=0.9, zorder=2))
    ax.scatter(np.arange(1, n + 1), np.zeros(n), s=70, marker="s", color="k", zorder=3)
    ax.set_xlim(0.4, n + 0.6)
    ax.set_ylim(-0.03 * span_max - 0.12, 0.26 * span_max + 0.1)  # arc3 with rad 0.5 peaks at span / 4
    ax.set_xticks(np.arange(1, n + 1), _vehicle_ticks(n), fontsize=7)
    ax.set_yticks([])
    for side in ("left", "right", "top"):
        ax.spines[side].set_visible(False)
    ax.set_xlabel("vehicle (direction of travel →)")
    return norm, cmap


def _draw_matrix(ax, w):
    from matplotlib import colormaps

    n = w.shape[0]
    shown = np.ma.masked_where(w <= 0, w)
    image = ax.imshow(shown, cmap=colormaps["viridis_r"], origin="lower", vmin=0.0,
                      extent=(0.5, n + 0.5, 0.5, n + 0.5))
    ticks = np.arange(1, n + 1) if n <= 20 else np.unique(np.linspace(1, n, 8).round().astype(int))
    labels = [f"{t} rear" if t == 1 else (f"{t} leader" if t == n else str(t)) for t in ticks]
    ax.set_xticks(ticks, labels, fontsize=7, rotation=90)
    ax.set_yticks(ticks, labels, fontsize=7)
    ax.set_xlabel("vehicle j")
    ax.set_ylabel("vehicle i")
    return image


def plot_graph(weights, *, beta=None, xi=None, ax=None, title=None, matrix=None):
    """The communication graph in vehicle order (1 = rear … n = leader) with β and its key numbers.

    Sparse graphs are drawn as arcs over the platoon (colour and width ∝
    weight k_ij); dense ones (more than 3n links, e.g. the complete graph)
    as the weight matrix, where every link stays readable.

    Parameters
    ----------
    weights : array (n, n)
    beta : float, optional, keyword-only
        Gain β [1/s], shown in the title with n, the link count, λ_2, λ_n and Ξ.
    xi : float, optional, keyword-only
        Total effective resistance Ξ [s].
    ax : Axes, optional, keyword-only
    title : str, optional, keyword-only
        First title line (default "communication graph").
    matrix : bool, optional, keyword-only
        Force the matrix (True) or the arc (False) view.

    Examples
    --------
    >>> import numpy as np
    >>> from riskdesign.app.plotting import plot_graph
    >>> path = np.diag(np.ones(3), 1); path = path + path.T
    >>> ax = plot_graph(path, beta=2.0)
    >>> len(ax.patches), ax.get_xticklabels()[0].get_text()
    (3, '1\\nrear')
    >>> plot_graph(np.ones((10, 10)) - np.eye(10)).get_xlabel()
    'vehicle j'
    """
    w = np.asarray(weights, dtype=float)
    n = w.shape[0]
    dense = np.count_nonzero(np.triu(w, 1)) > 3 * n if matrix is None else matrix
    ax = ax if ax is not None else new_axes((5.2, 4.6) if dense else (min(12.0, max(5.2, 0.6 * n)), 3.0))
    if dense:
        mappable = _draw_matrix(ax, w)
    else:
        from matplotlib.cm import ScalarMappable

        mappable = ScalarMappable(*_draw_arcs(ax, w))
    ax.figure.colorbar(mappable, ax=ax, label=LABELS["weight"], shrink=0.85, pad=0.01)
    ax.set_title(f"{title or 'communication graph'}\n{_key_numbers(w, beta, xi)}", fontsize=8.5)
    return ax


# --------------------------------------------------------------------------- per-pair profiles

def plot_risk_profile(profiles: dict, *, quantity="sigma", ax=None, title=None):
    """Per-pair values of several labelled designs (``+inf`` in the ∞ band, counted).

    ``quantity`` is ``"sigma"``, ``"collision"`` or ``"detachment"`` (sets the y label and unit).

    Examples
    --------
    >>> import numpy as np
    >>> from riskdesign.app.plotting import plot_risk_profile
    >>> ax = plot_risk_profile({"start": [np.inf, 0.4], "design": [0.2, 0.2]}, quantity="collision")
    >>> ax.get_ylabel()
    'collision risk $\\\\mathcal{R}^{C,i}_{\\\\varepsilon}$ [–]'
    """
    ax = ax if ax is not None else new_axes()
    sizes = [np.size(v) for v in profiles.values() if v is not None]
    plot_values(ax, np.arange(1, (max(sizes) if sizes else 0) + 1), profiles)
    ax.set_xlabel(LABELS["pair"])
    ax.set_ylabel(LABELS[quantity])
    if sizes:
        ax.set_xticks(np.arange(1, max(sizes) + 1))
    if title:
        ax.set_title(title, fontsize=9)
    return ax


def plot_design_profiles(designs: dict, *, title=None):
    """σ_i and, where they exist, collision and detachment risks of labelled designs, side by side.

    ``designs`` maps a label to a dict with ``sigma`` and optional
    ``collision``, ``detachment`` arrays (e.g. :func:`riskdesign.app.kinds.evaluate.evaluate_design`).
    Returns the array of axes.

    Examples
    --------
    >>> from riskdesign.app.plotting import plot_design_profiles
    >>> axes = plot_design_profiles({"design": {"sigma": [0.1, 0.2], "collision": [0.0, 0.3],
    ...                                         "detachment": None}})
    >>> len(axes)
    2
    """
    kinds = [k for k in ("sigma", "collision", "detachment")
             if any(d.get(k) is not None for d in designs.values())]
    axes = np.atleast_1d(new_axes((4.4 * len(kinds), 3.5), ncols=len(kinds)))
    for ax, kind in zip(axes, kinds):
        plot_risk_profile({label: d.get(kind) for label, d in designs.items()}, quantity=kind, ax=ax)
    if title:
        axes[0].figure.suptitle(title, fontsize=9)
    return axes


# --------------------------------------------------------------------------- optimizer and frontier

def plot_convergence(history, *, ax=None, title="interior-point convergence",
                     empty_note="no interior-point iterations"):
    r"""KKT residual, relative objective gap, barrier μ and step length per accepted step (log scale).

    ``history`` is :attr:`riskdesign.DesignResult.history`: rows of
    (scaled objective F, KKT residual E_0, barrier μ, step length α).  The
    gap :math:`|F_k - F_\mathrm{final}| / |F_\mathrm{final}|` is exactly 0 at
    the last step, which a log axis cannot show: that point is left out.
    An empty history (a design certified without a solve) draws
    ``empty_note`` instead of empty axes.

    Examples
    --------
    >>> import numpy as np
    >>> from riskdesign.app.plotting import plot_convergence
    >>> h = np.array([[2.0, 1e-1, 1e-1, 1.0], [1.5, 1e-4, 1e-3, 1.0], [1.4, 1e-9, 1e-9, 1.0]])
    >>> [line.get_label() for line in plot_convergence(h).get_lines()][:2]
    ['KKT residual $E_0$ (scaled)', 'objective gap $|F_k - F_{\\mathrm{final}}|\\,/\\,|F_{\\mathrm{final}}|$']
    """
    ax = ax if ax is not None else new_axes()
    h = np.asarray(history, dtype=float)
    h = h[np.all(np.isfinite(h[:, :3]), axis=1)] if h.ndim == 2 else np.zeros((0, 4))
    if h.shape[0]:
        it = np.arange(h.shape[0])
        f, kkt, mu, step = h[:, 0], h[:, 1], h[:, 2], h[:, 3]
        final = f[-1]
        gap = np.abs(f - final) / max(abs(final), 1e-300)
        positive = lambda v: np.where(v > 0, v, np.nan)  # noqa: E731 - log axis: 0 is not drawable
        ax.semilogy(it, positive(kkt), "o-", ms=3, label="KKT residual $E_0$ (scaled)")
        ax.semilogy(it, positive(gap), "s-", ms=3,
                    label=r"objective gap $|F_k - F_{\mathrm{final}}|\,/\,|F_{\mathrm{final}}|$")
        ax.semilogy(it, positive(mu), ":", label=r"barrier parameter $\mu$")
        ax.semilogy(it, positive(step), "x", ms=4, color="0.4", label=r"step length $\alpha$")
        ax.legend(fontsize=7)
    else:
        import textwrap

        # wrapped here: matplotlib's wrap=True wraps at the figure's edge, so centred text ran over the y-label
        ax.text(0.5, 0.5, textwrap.fill(empty_note, 46), ha="center", va="center", fontsize=9,
                transform=ax.transAxes)
        ax.set_xticks([])
        ax.set_yticks([])
    ax.set_xlabel("interior-point iteration $k$")
    ax.set_ylabel("dimensionless [–]")
    ax.set_title(title + " (F: the solver's scaled objective)", fontsize=9)
    return ax


def plot_frontier(front, *, xi_bound=None, tradeoff=None, ax=None):
    """Frontier points, Pareto set, and the Theorem 6 / Theorem 7 bounds.

    ``xi_bound`` is the Theorem 6 value (vertical line Ξ > bound);
    ``tradeoff`` the Theorem 7 constant ``C`` (curve ``risk = C / sqrt(Ξ)``).
    Points with an infinite risk are drawn in the ∞ band and counted.
    """
    ax = ax if ax is not None else new_axes()
    xi, risk = np.asarray(front.xi, dtype=float), np.asarray(front.max_risk, dtype=float)
    pareto = np.asarray(front.pareto, dtype=bool)
    counts = plot_values(ax, xi, {"sweep points": risk}, markers="o")
    ax.get_lines()[0].set(color="0.6", ls="none")
    order = np.argsort(xi[pareto])
    ax.plot(xi[pareto][order], risk[pareto][order], "-o", color="tab:red", ms=4, label="Pareto set")
    if xi_bound is not None and np.isfinite(xi_bound):
        ax.axvline(xi_bound, color="k", ls="--", lw=1, label=r"Theorem 6: $\Xi$ > this bound")
    if tradeoff is not None and np.isfinite(tradeoff) and tradeoff > 0:
        grid = np.linspace(max(np.nanmin(xi) * 0.8, 1e-9), np.nanmax(xi) * 1.2, 200)
        ax.plot(grid, tradeoff / np.sqrt(grid), color="tab:green", lw=1, label=r"Theorem 7: $C/\sqrt{\Xi}$")
    ax.set_xlabel(LABELS["xi"])
    kind = front.risk_name if front.risk_name in LABELS else "sigma"
    ax.set_ylabel("max over pairs of " + LABELS[kind][0].lower() + LABELS[kind][1:])
    infinite = counts["sweep points"]
    ax.set_title("risk–connectivity frontier" + (f" ({infinite} of {xi.size} points ∞)" if infinite else ""),
                 fontsize=9)
    ax.legend(fontsize=8)
    return ax


def plot_sweep(values, curves: dict, *, parameter, title=None, series_label="max over pairs"):
    """One panel per quantity (``sigma``, ``collision``, ``detachment``) against a swept parameter.

    ``curves`` maps a quantity to its values over ``values`` (``None`` to
    skip it); unstable points (σ = ``+inf``) are drawn in the ∞ band and
    counted, never dropped.  Returns the array of axes.

    Examples
    --------
    >>> import numpy as np
    >>> from riskdesign.app.plotting import plot_sweep
    >>> axes = plot_sweep([1.0, 2.0, 3.0], {"sigma": [0.3, 0.2, np.inf], "collision": None}, parameter="scale")
    >>> len(axes), axes[0].get_legend().get_texts()[0].get_text()
    (1, 'max over pairs (1 of 3 ∞)')
    """
    kinds = [k for k in ("sigma", "collision", "detachment") if curves.get(k) is not None]
    axes = np.atleast_1d(new_axes((4.4 * len(kinds), 3.4), ncols=len(kinds)))
    for ax, kind in zip(axes, kinds):
        plot_values(ax, values, {series_label: curves[kind]})
        ax.set_xlabel(PARAMETER_LABELS.get(parameter, parameter))
        ax.set_ylabel(LABELS[kind])
    axes[0].figure.suptitle(title or f"sweep over {parameter}", fontsize=9)
    return axes
