"""Tests of riskdesign.app.plotting and the figure helpers of the experiment kinds.

What a reader of the figures relies on: no global matplotlib backend switch
(a notebook user's backend and pyplot figures are untouched), every data
axis names its unit, ``+inf`` is drawn in its own band and counted (never
dropped), the graph is drawn in vehicle order with β, and files are PNGs
written atomically with mode 0644.
"""

from __future__ import annotations

import ast
import pathlib
import stat
import subprocess
import sys
import types

import numpy as np
import pytest

from riskdesign.app import plotting
from riskdesign.app.kinds.paper import Record, new_figure

PACKAGE = pathlib.Path(plotting.__file__).resolve().parents[1]


def _inf_markers(ax):
    """Lines drawn as open triangles (the ∞ markers) and their y values."""
    return [line for line in ax.get_lines() if line.get_marker() == "^"]


def test_no_module_switches_the_backend_or_uses_pyplot():
    """AST scan of the whole package: no ``matplotlib.use`` call, no pyplot import."""
    offenders = []
    for path in PACKAGE.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Call) and getattr(node.func, "attr", None) == "use" \
                    and getattr(node.func.value, "id", None) == "matplotlib":
                offenders.append(f"{path.name}: matplotlib.use")
            names = [a.name for a in node.names] if isinstance(node, (ast.Import, ast.ImportFrom)) else []
            module = getattr(node, "module", None) or ""
            if "matplotlib.pyplot" in names or module == "matplotlib.pyplot" or \
                    (module == "matplotlib" and "pyplot" in names):
                offenders.append(f"{path.name}: pyplot")
    assert offenders == []


def test_a_users_backend_and_pyplot_figures_are_untouched(tmp_path):
    """In a fresh interpreter with a non-Agg backend chosen by the 'user'."""
    script = f"""
import matplotlib
matplotlib.use("svg")
import matplotlib.pyplot as plt
mine = plt.figure()
import numpy as np
from riskdesign.app import plotting
from riskdesign.app.kinds.paper import Record, new_figure
plotting.save_figure(plotting.plot_graph(np.ones((4, 4)) - np.eye(4), beta=1.0), {str(tmp_path / "g.png")!r})
fig, axes = new_figure()
axes[0, 0].plot([0, 1])
Record({str(tmp_path / "rec")!r}, "x").figure(fig, "f", "fig: f", "caption")
assert matplotlib.get_backend().lower() == "svg", matplotlib.get_backend()
assert plt.get_fignums() == [mine.number], plt.get_fignums()
print("ok")
"""
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "ok"
    assert (tmp_path / "g.png").read_bytes()[:4] == b"\x89PNG"
    assert (tmp_path / "rec" / "f.png").read_bytes()[:4] == b"\x89PNG"


def test_save_figure_writes_a_png_with_mode_0644_and_no_temporary_file(tmp_path):
    import os

    saved = os.umask(0o022)
    try:
        path = plotting.save_figure(plotting.plot_risk_profile({"a": [0.1, 0.2]}), tmp_path / "sub" / "p.png")
    finally:
        os.umask(saved)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert stat.S_IMODE(path.stat().st_mode) == 0o644
    assert [p.name for p in path.parent.iterdir()] == ["p.png"]


def test_record_figure_is_written_atomically_with_mode_0644(tmp_path):
    import os

    saved = os.umask(0o022)
    try:
        rec = Record(tmp_path, "x")
        fig, axes = new_figure(ncols=2)
        axes[0, 1].plot([1, 2], [3, 4])
        rec.figure(fig, "two", "fig: two", "two panels")
    finally:
        os.umask(saved)
    assert stat.S_IMODE((tmp_path / "two.png").stat().st_mode) == 0o644
    assert rec.figures == [{"file": "two.png", "label": "fig: two", "caption": "two panels"}]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["two.png"]


# --------------------------------------------------------------------------- +inf


def test_infinite_values_go_to_a_band_above_the_data_and_are_counted():
    ax = plotting.new_axes()
    counts = plotting.plot_values(ax, [1, 2, 3, 4], {"start": [0.5, np.inf, np.inf, 1.0], "design": [0.2] * 4})
    assert counts == {"start": 2, "design": 0}
    (markers,) = _inf_markers(ax)
    assert list(markers.get_xdata()) == [2.0, 3.0]
    level = markers.get_ydata()[0]
    assert level > 1.0 and ax.get_ylim()[1] > level  # above every finite value, inside the axes
    assert ax.get_yticklabels()[-1].get_text() == "∞"
    assert ax.get_yticks()[-1] == pytest.approx(level)
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["start (2 of 4 ∞)", "design"]


def test_an_all_infinite_series_is_drawn_and_labelled():
    ax = plotting.plot_risk_profile({"start": [np.inf] * 3}, quantity="collision")
    (markers,) = _inf_markers(ax)
    assert markers.get_xdata().size == 3
    assert ax.get_legend().get_texts()[0].get_text() == "start (3 of 3 ∞)"


def test_sweep_keeps_unstable_points():
    values = [1.0, 2.0, 3.0, 4.0]
    axes = plotting.plot_sweep(values, {"sigma": [0.3, 0.2, np.inf, np.inf], "collision": [np.inf, 1.0, np.inf, np.inf],
                                        "detachment": None}, parameter="scale")
    assert len(axes) == 2
    drawn = [sorted(_inf_markers(ax)[0].get_xdata()) for ax in axes]
    assert drawn == [[3.0, 4.0], [1.0, 3.0, 4.0]]
    assert axes[0].get_xlabel().startswith("common gain")


def test_frontier_counts_infinite_points_in_its_title():
    front = types.SimpleNamespace(xi=np.array([10.0, 20.0, 30.0]), max_risk=np.array([np.inf, 0.5, 0.4]),
                                  pareto=np.array([False, False, True]), risk_name="collision")
    ax = plotting.plot_frontier(front, xi_bound=5.0, tradeoff=1.0)
    assert "1 of 3 points ∞" in ax.get_title()
    assert "[s]" in ax.get_xlabel() and "[–]" in ax.get_ylabel()


# --------------------------------------------------------------------------- labels and the graph


@pytest.mark.parametrize("quantity, unit", [("sigma", "[m]"), ("collision", "[–]"), ("detachment", "[1/m]")])
def test_profiles_name_the_quantity_and_its_unit(quantity, unit):
    ax = plotting.plot_risk_profile({"a": [0.1, 0.2, 0.3]}, quantity=quantity)
    assert ax.get_ylabel().endswith(unit)
    assert "pair" in ax.get_xlabel()


def test_design_profiles_show_collision_and_detachment_together():
    designs = {"start": {"sigma": [0.3, np.inf], "collision": [np.inf, np.inf], "detachment": [1.0, np.inf]},
               "design": {"sigma": [0.1, 0.1], "collision": [0.2, 0.2], "detachment": [0.0, 0.0]}}
    axes = plotting.plot_design_profiles(designs)
    assert [ax.get_ylabel().split(" ")[0] for ax in axes] == ["gap", "collision", "detachment"]
    assert all("[" in ax.get_ylabel() for ax in axes)


def test_every_sweep_parameter_has_a_unit():
    assert all("[" in label for label in plotting.PARAMETER_LABELS.values())
    assert all("[" in label for key, label in plotting.LABELS.items() if key != "pair")


def test_convergence_defines_its_quantities_and_skips_the_exact_zero_gap():
    history = np.array([[2.0, 1e-1, 1e-1, np.nan], [1.5, 1e-4, 1e-3, 1.0], [1.4, 1e-9, 1e-9, 0.5]])
    ax = plotting.plot_convergence(history)
    labels = [line.get_label() for line in ax.get_lines()]
    assert labels[0].startswith("KKT residual") and labels[1].startswith("objective gap")
    assert "barrier parameter" in labels[2] and "step length" in labels[3]
    gap = ax.get_lines()[1].get_ydata()
    assert np.isnan(gap[-1]) and np.all(np.isfinite(gap[:-1]))
    assert "J" not in "".join(labels)


def test_an_empty_history_says_why_instead_of_drawing_empty_axes():
    ax = plotting.plot_convergence(np.zeros((0, 4)), empty_note="certified without a solve")
    assert not ax.get_lines() and [t.get_text() for t in ax.texts] == ["certified without a solve"]


def test_sparse_graph_is_drawn_as_arcs_in_vehicle_order_with_beta():
    n = 6
    w = np.zeros((n, n))
    for i, j, k in [(0, 1, 1.0), (1, 2, 2.0), (2, 3, 1.0), (3, 4, 1.0), (4, 5, 1.0), (0, 5, 0.5)]:
        w[i, j] = w[j, i] = k
    ax = plotting.plot_graph(w, beta=2.2, xi=7.5)
    assert len(ax.patches) == 6
    ticks = [t.get_text() for t in ax.get_xticklabels()]
    assert ticks[0] == "1\nrear" and ticks[-1] == f"{n}\nleader"
    assert "β" in ax.get_title() or r"\beta" in ax.get_title()
    assert "2.2" in ax.get_title() and "6 links" in ax.get_title()
    # no empty half canvas: the tallest arc (span 5, peak 5/4) fills the axes
    assert ax.get_ylim()[1] < 1.6


def test_dense_graph_is_drawn_as_its_weight_matrix():
    n = 10
    ax = plotting.plot_graph(1.111 * (np.ones((n, n)) - np.eye(n)), beta=2.2)
    (image,) = ax.get_images()
    assert image.get_array().shape == (n, n)
    assert np.ma.is_masked(image.get_array()[0, 0])  # the diagonal (no self-link) is blank
    assert ax.get_xlabel() == "vehicle j" and ax.get_ylabel() == "vehicle i"
    assert "45 links" in ax.get_title()
