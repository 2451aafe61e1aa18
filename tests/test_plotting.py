"""Figures: returned artists, labels and units, bounds, greyscale styles, files."""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.colors import to_rgba  # noqa: E402
from matplotlib.path import Path as MplPath  # noqa: E402

import lurempc as lm  # noqa: E402
from lurempc import plotting as pl  # noqa: E402
from lurempc.control.base import ControlLaw  # noqa: E402
from lurempc.simulate import Trajectory, simulate  # noqa: E402

POINT_TOL = 1e-4  # relative: an ellipse drawn with 400 points vs its exact extent
LINE_TOL = 1e-12  # a drawn bound vs its value

SYSTEM = lm.LureSystem([[0.0, 1.0], [-1.0, -0.5]], [[0.0], [1.0]], [[0.0], [1.0]], [[1.0, 0.0]], beta=1.0)
K = np.array([[-1.0, -1.5]])


class HeldFeedback:
    """u = K x(t_k) held constant between samples (zero-order hold)."""

    sample_time = 0.25

    def reset(self) -> None:
        pass

    def law(self, t, x):
        return ControlLaw(input=K @ x)


@pytest.fixture(scope="module")
def runs():
    kw = dict(nonlinearity=np.tanh, Q=np.eye(2), R=np.eye(1), constraints=lm.Constraints.box(2, 1, u_max=2.0))
    return {
        "continuous": simulate(SYSTEM, lm.LinearFeedback(K), [1.0, 0.0], 2.0, **kw),
        "held": simulate(SYSTEM, HeldFeedback(), [1.0, 0.0], 2.0, **kw),
    }


@pytest.fixture(autouse=True)
def close_figures():
    yield
    plt.close("all")


def synthetic(x, *, max_constraint=None):
    """A Trajectory with the given states (n = x.shape[1], m = 1) at t = 0, 1, 2, ..."""
    x = np.asarray(x, dtype=float)
    T = len(x)
    z = np.zeros(0)
    return Trajectory(
        t=np.arange(T, dtype=float),
        x=x,
        u=np.zeros((T, 1)),
        cost=np.arange(T, dtype=float),
        sample_times=z,
        event_times=z,
        law_times=z,
        compute_times=z,
        step_info=(),
        max_constraint=max_constraint,
    )


def is_grey(color) -> bool:
    r, g, b, _ = to_rgba(color)
    return r == g == b


def all_line_colours(fig):
    return [ln.get_color() for ax in fig.axes for ln in ax.get_lines()]


def legend_texts(legend):
    return [t.get_text() for t in legend.get_texts()]


# -- cost ---------------------------------------------------------------------------------
def test_plot_cost_draws_each_run_with_labels_and_legend(runs):
    art = pl.plot_cost(runs)
    ax = art.axes[0]
    assert set(art.lines) == set(runs)
    for name, (line,) in art.lines.items():
        np.testing.assert_array_equal(line.get_ydata(), runs[name].cost)
    assert ax.get_xlabel() == "$t$ [s]" and ax.get_ylabel() == "$J$"
    assert legend_texts(art.legends[0]) == list(runs)
    assert ax.get_legend() is art.legends[0]
    assert pl.plot_cost(runs, time_unit=None, cost_unit="J").axes[0].get_xlabel() == "$t$"


def test_default_styles_are_grey_and_distinct():
    assert all(is_grey(s["color"]) for s in pl.DEFAULT_STYLES) and is_grey(pl.BOUND_STYLE["color"])
    pairs = {(to_rgba(s["color"]), str(s["linestyle"])) for s in pl.DEFAULT_STYLES}
    assert len(pairs) == len(pl.DEFAULT_STYLES)
    many = {f"run {k}": synthetic(np.ones((3, 2)) * k) for k in range(10)}
    art = pl.plot_cost(many)
    assert all(is_grey(c) for c in all_line_colours(art.figure))
    styles = [(ln.get_color(), ln.get_linestyle()) for (ln,) in list(art.lines.values())[:8]]
    assert len(set(styles)) == 8  # the first eight runs are told apart without colour


def test_styles_mapping_overrides_one_name(runs):
    art = pl.plot_cost(runs, styles={"held": {"color": "0.3", "linestyle": ":"}})
    (held,) = art.lines["held"]
    (cont,) = art.lines["continuous"]
    assert to_rgba(held.get_color()) == to_rgba("0.3") and held.get_linestyle() == ":"
    assert to_rgba(cont.get_color()) == to_rgba(pl.DEFAULT_STYLES[0]["color"])


# -- state and input ----------------------------------------------------------------------
def test_state_and_input_bounds_labels_and_steps(runs):
    art = pl.plot_state_and_input(runs, u_bounds=1.5, x_bounds=(-0.5, 2.0))
    ax_x, ax_u = art.axes
    assert ax_x.get_ylabel() == "$x_{1}$ [rad]" and ax_u.get_ylabel() == "$u$ [N m]"
    assert ax_x.get_xlabel() == ax_u.get_xlabel() == "$t$ [s]"
    u_lines = [b for b in art.bounds if b.axes is ax_u]
    x_lines = [b for b in art.bounds if b.axes is ax_x]
    np.testing.assert_allclose(sorted(b.get_ydata()[0] for b in u_lines), [-1.5, 1.5], atol=LINE_TOL)
    np.testing.assert_allclose(sorted(b.get_ydata()[0] for b in x_lines), [-0.5, 2.0], atol=LINE_TOL)
    assert all(b.get_linestyle() != "-" for b in art.bounds)  # dashed
    assert legend_texts(art.legends[0]) == [*runs, "constraint"]
    # the held input is drawn as stored: repeated sampling instants, so visible steps
    held = runs["held"]
    x_data = art.lines["held"][1].get_xdata()
    np.testing.assert_array_equal(x_data, held.t)
    assert np.any(np.diff(x_data) == 0.0)
    np.testing.assert_array_equal(art.lines["held"][1].get_ydata(), held.u[:, 0])
    assert all(is_grey(c) for c in all_line_colours(art.figure))


def test_state_and_input_bounds_from_constraints_and_units(runs):
    cons = lm.Constraints.box(2, 1, x_max=[0.8, None], u_max=2.0)
    art = pl.plot_state_and_input(runs, state_index=1, constraints=cons, x_unit="rad/s", u_unit=None)
    ax_x, ax_u = art.axes
    assert ax_x.get_ylabel() == "$x_{2}$ [rad/s]" and ax_u.get_ylabel() == "$u$"
    assert [b for b in art.bounds if b.axes is ax_x] == []  # x2 has no bound
    np.testing.assert_allclose(sorted(b.get_ydata()[0] for b in art.bounds), [-2.0, 2.0], atol=LINE_TOL)
    art1 = pl.plot_state_and_input(runs, constraints=cons)
    x_lines = [b for b in art1.bounds if b.axes is art1.axes[0]]
    np.testing.assert_allclose(sorted(b.get_ydata()[0] for b in x_lines), [-0.8, 0.8], atol=LINE_TOL)


def test_state_and_input_on_given_axes_makes_no_figure(runs):
    fig, axes = plt.subplots(1, 2)
    before = plt.get_fignums()
    art = pl.plot_state_and_input(runs, axes=axes)
    assert plt.get_fignums() == before and art.axes == tuple(axes) and art.figure is fig
    assert axes[0].get_legend() is art.legends[0]  # inside the given axes


def test_bad_arguments(runs):
    with pytest.raises(lm.DimensionError, match="state_index"):
        pl.plot_state_and_input(runs, state_index=2)
    with pytest.raises(lm.DimensionError):
        pl.plot_state_and_input(runs, constraints=lm.Constraints.box(3, 1, u_max=1.0))
    with pytest.raises(ValueError, match="lower < upper"):
        pl.plot_state_and_input(runs, u_bounds=(1.0, -1.0))
    with pytest.raises(ValueError, match="non-empty mapping"):
        pl.plot_cost({})
    with pytest.raises(TypeError, match="Trajectory"):
        pl.plot_cost({"a": np.zeros(3)})


# -- ellipsoids ---------------------------------------------------------------------------
E3 = lm.Ellipsoid(np.array([[2.0, 0.6, 0.3], [0.6, 1.0, 0.4], [0.3, 0.4, 1.5]]), 1.0)


def test_projection_contains_runs_of_the_ellipsoid_but_slice_does_not(rng):
    d = rng.normal(size=(500, 3))
    on_boundary = np.array([E3.boundary_point(v) for v in d])  # points of the 3-D ellipsoid
    runs = {"points": synthetic(on_boundary)}
    proj = pl.plot_ellipsoids({"E": E3}, i=0, j=2, trajectories=runs)
    slic = pl.plot_ellipsoids({"E": E3}, i=0, j=2, kind="slice", trajectories=runs)
    y = on_boundary[:, [0, 2]]
    proj_path = MplPath(proj.regions["E"][0].get_xydata())
    slice_path = MplPath(slic.regions["E"][0].get_xydata())
    assert proj_path.contains_points(y, radius=POINT_TOL).all()
    assert not slice_path.contains_points(y).all()
    ext = np.abs(proj.regions["E"][0].get_xdata()).max()
    assert ext == pytest.approx(E3.support([1.0, 0.0, 0.0]), rel=POINT_TOL)
    np.testing.assert_array_equal(proj.lines["points"][0].get_xdata(), on_boundary[:, 0])
    assert proj.axes[0].get_xlabel() == "$x_{1}$ [rad]" and proj.axes[0].get_ylabel() == "$x_{3}$ [rad]"
    assert "projection" in proj.axes[0].get_title() and "slice" in slic.axes[0].get_title()


def test_plane_constraint_lines_only_for_rows_in_the_plane():
    C = [
        [1.0, 0.0, 0.0],
        [-1.0, 0.0, 0.0],
        [0.0, 0.0, 0.5],
        [0.5, 0.0, 0.5],  # in the (x1, x3) plane
        [0.0, 1.0, 0.0],
        [1.0, 1.0, 0.0],
        [0.0, 0.0, 0.0],
    ]  # involve x2, or u
    D = [[0.0]] * 6 + [[1.0]]
    cons = lm.Constraints(C, D)
    art = pl.plot_ellipsoids({"E": E3}, constraints=cons)
    assert len(art.bounds) == 4
    ax = art.axes[0]
    x_lo, x_hi = ax.get_xlim()
    y_lo, y_hi = ax.get_ylim()
    for line, c in zip(art.bounds, np.array(C)[:4][:, [0, 2]], strict=True):
        p1, p2 = np.array(line.get_xy1()), np.array(line.get_xy2())
        assert c @ p1 == pytest.approx(1.0) and c @ p2 == pytest.approx(1.0)
        assert x_lo <= p1[0] <= x_hi and y_lo <= p1[1] <= y_hi  # the nearest point to 0 is in view
        assert line.get_linestyle() != "-"
    assert legend_texts(art.legends[0]) == ["E", "state constraint"]


def test_nested_sequence_thin_and_labelled_once():
    nest = [lm.Ellipsoid(np.eye(3), a) for a in (1.0, 0.5, 0.25)]
    art = pl.plot_ellipsoids({"outer": E3, "nest": nest})
    assert len(art.regions["nest"]) == 3
    assert all(ln.get_linewidth() < art.regions["outer"][0].get_linewidth() for ln in art.regions["nest"])
    assert legend_texts(art.legends[0]) == ["outer", "nest"]
    assert all(is_grey(c) for c in all_line_colours(art.figure))


def test_ellipsoid_bad_arguments():
    with pytest.raises(ValueError, match="kind"):
        pl.plot_ellipsoids({"E": E3}, kind="section")
    with pytest.raises(lm.DimensionError, match="different"):
        pl.plot_ellipsoids({"E": E3}, i=1, j=1)
    with pytest.raises(lm.DimensionError, match="state sizes"):
        pl.plot_ellipsoids({"E": E3, "F": lm.Ellipsoid(np.eye(2), 1.0)})
    with pytest.raises(ValueError, match="nothing to draw"):
        pl.plot_ellipsoids({})


# -- robustness ---------------------------------------------------------------------------
def results_grid():
    x = np.linspace([1.0, 0.0], [0.0, 0.0], 5)
    return {
        "A": {"nominal": synthetic(x, max_constraint=0.5), "edge": synthetic(0.5 * x, max_constraint=0.9)},
        "B": {"nominal": synthetic(x, max_constraint=0.7), "edge": synthetic(0.2 * x, max_constraint=1.2)},
    }


def test_plot_robustness_grid_and_chart():
    res = results_grid()
    art = pl.plot_robustness(res, x_bounds=1.5, u_bounds=2.0)
    assert len(art.axes) == 2 * 2 + 1
    assert [ax.get_title() for ax in art.axes[:2]] == ["A", "B"]
    assert art.axes[0].get_ylabel() == "$x_{1}$ [rad]" and art.axes[2].get_ylabel() == "$u$ [N m]"
    assert len(art.lines["edge"]) == 2 * 2 + 1  # x and u curves per controller, one set of markers
    marks = art.lines["edge"][-1]
    np.testing.assert_allclose(marks.get_ydata(), [0.9, 1.2])
    limit = art.bounds[-1]
    assert limit.get_ydata()[0] == pytest.approx(1.0) and limit.get_linestyle() != "-"
    assert art.axes[-1].get_ylim()[1] > 1.2  # the violation is in view
    assert legend_texts(art.legends[0]) == ["nominal", "edge", "constraint"]
    assert all(is_grey(c) for c in all_line_colours(art.figure) if c != "none")


def test_plot_robustness_without_chart_in_a_subfigure():
    fig = plt.figure()
    (sub,) = fig.subfigures(1, 1, squeeze=False)[0]
    art = pl.plot_robustness(results_grid(), figure=sub, chart=False)
    assert len(art.axes) == 4 and art.figure is fig


def test_constraint_values_need_values():
    res = {"A": {"nominal": synthetic(np.ones((3, 2)))}}
    with pytest.raises(ValueError, match="max_constraint"):
        pl.plot_constraint_values(res)
    cons = lm.Constraints.box(2, 1, x_max=[0.5, None])
    art = pl.plot_constraint_values(res, constraints=cons)
    np.testing.assert_allclose(art.lines["nominal"][0].get_ydata(), [2.0])


# -- files --------------------------------------------------------------------------------
@pytest.mark.parametrize(("fmt", "magic"), [("png", b"\x89PNG"), ("svg", b"<?xml"), ("pdf", b"%PDF")])
def test_save_figure_formats(tmp_path, runs, fmt, magic):
    fig = pl.plot_cost(runs).figure
    out = pl.save_figure(fig, tmp_path / "deep" / "dir" / f"cost.{fmt}")
    assert out.read_bytes()[: len(magic)] == magic
    assert not plt.fignum_exists(fig.number)  # closed


def test_save_figure_format_argument_and_errors(tmp_path, runs):
    out = pl.save_figure(pl.plot_cost(runs).figure, tmp_path / "cost.figure", format="pdf")
    assert out.read_bytes()[:4] == b"%PDF"
    fig = pl.plot_cost(runs).figure
    with pytest.raises(ValueError, match="png, .svg or .pdf"):
        pl.save_figure(fig, tmp_path / "cost.jpg")
