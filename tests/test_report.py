"""Figures: the true-loop shading of the level-set figures, and what the legends name (what is drawn)."""

from pathlib import Path

import numpy as np
from conftest import SQUARE, make

from uavcert.report import true_outcome_slice
from uavcert.simulate import SimulateOptions


def test_true_outcome_slice_marks_the_obstacle_and_the_states_dead_ahead_unsafe_and_the_far_side_safe():
    scene = make([SQUARE])  # square x in [-1, 1], y in [4, 6]; domain x in [-12, 12], y in [-12, 30]
    gx, gy, unsafe = true_outcome_slice(scene, psi=0.0, grid=25, options=SimulateOptions(dt=0.02))
    assert gx.shape == gy.shape == unsafe.shape and gx.shape[1] == 25
    assert np.allclose(gx[0, [0, -1]], [-12.0, 12.0]) and np.allclose(gy[[0, -1], 0], [-12.0, 30.0])

    def at(x, y):
        i, j = np.argmin(np.abs(gy[:, 0] - y)), np.argmin(np.abs(gx[0] - x))
        return bool(unsafe[i, j])

    # Inside the square: unsafe by definition. Heading north from 11 m left of it, the square
    # is 31-39 degrees off to the right: the run turns away from it and leaves the domain.
    assert at(0.0, 5.0)
    assert not at(-11.0, -11.0)
    # Beyond the square (north of it, heading away): nothing ahead, safe.
    assert not at(0.0, 8.0)


def test_true_outcome_slice_through_worker_processes_is_the_same():
    """The runs split over 2 worker processes give the mask of one batch here (odd grid: unequal halves)."""
    from uavcert.campaign import process_map

    scene = make(obstacles=[SQUARE])
    here = true_outcome_slice(scene, psi=0.2, grid=13, options=SimulateOptions(dt=0.02))
    there = true_outcome_slice(scene, psi=0.2, grid=13, options=SimulateOptions(dt=0.02), mapper=process_map(2))
    assert here[2].any() and not here[2].all()
    for a, b in zip(here, there, strict=True):
        assert np.array_equal(a, b)


def test_level_set_legend_names_grey_only_where_the_slice_has_unsafe_states():
    """The legend says what each colour is; it never promises grey states a slice does not have."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from uavcert.report import _level_legend

    def labels(*args):
        fig, ax = plt.subplots()
        _level_legend(ax, *args)
        legend = ax.get_legend()
        out = [t.get_text() for t in legend.get_texts()] if legend else []
        plt.close(fig)
        return out

    assert labels([0, 2], True, True) == ["B_0 = 0 (obstacle 0)", "B_2 = 0 (obstacle 2)", "max_i B_i = 0",
                                          "certified (max_i B_i <= 0)", "true loop unsafe"]
    assert labels([1], True, False)[-1] == "true loop unsafe: none outside the obstacles here"
    assert labels([], False, None) == []  # nothing certified, the true loop not run: no entry at all


def test_unsafe_states_inside_obstacles_alone_do_not_count_as_grey():
    """Grey under an obstacle is hidden: only unsafe states in free space make the legend name grey."""
    from uavcert.report import _unsafe_outside

    scene = make([SQUARE])  # square x in [-1, 1], y in [4, 6]
    tx, ty = np.meshgrid([-5.0, 0.0, 5.0], [0.0, 5.0])
    inside = np.array([[False, False, False], [False, True, False]])  # (0, 5): in the square
    assert not _unsafe_outside(scene, tx, ty, inside)
    assert _unsafe_outside(scene, tx, ty, inside | np.array([[True, False, False], [False, False, False]]))


# ----------------------------------------------------------------------------- legends: what is drawn, readable

CORRIDOR_WALLS = [
    [[-8.0, -100.0], [-5.0, -100.0], [-5.0, 100.0], [-8.0, 100.0]],
    [[5.0, -100.0], [8.0, -100.0], [8.0, 100.0], [5.0, 100.0]],
]


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _labels(ax):
    legend = ax.get_legend()
    return [t.get_text() for t in legend.get_texts()] if legend else []


def _no_overlap(fig, ax):
    """The legend lies inside the figure and clear of the x tick labels and the x label (after the layout)."""
    fig.tight_layout()
    fig.tight_layout()  # as uavcert.figures._save does
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    box = ax.get_legend().get_window_extent(r)
    page = fig.bbox
    assert page.x0 - 1 <= box.x0 and box.x1 <= page.x1 + 1 and page.y0 - 1 <= box.y0
    for t in [ax.xaxis.label, *ax.get_xticklabels()]:
        if t.get_visible() and t.get_text():
            assert not box.overlaps(t.get_window_extent(r)), t.get_text()


def _simulation_labels(scene, starts, options, figsize=(7, 9)):
    from uavcert.figures import draw_simulation
    from uavcert.simulate import simulate

    plt = _plt()
    res = simulate(scene, np.asarray(starts, dtype=float), options)
    fig, ax = plt.subplots(figsize=figsize)
    draw_simulation(ax, scene, res)
    out = _labels(ax)
    _no_overlap(fig, ax)
    assert all(t.get_fontsize() >= 9 for t in ax.get_legend().get_texts())
    plt.close(fig)
    return res, out


def test_simulation_legend_names_only_the_outcomes_drawn_with_their_counts_and_the_aircraft():
    """No run reaches the horizon here: the legend must not list it; it counts the others and names the drone."""
    from uavcert.simulate import Outcome

    scene = make([SQUARE])  # square x in [-1, 1], y in [4, 6]
    starts = [[-6.0, -10.0, 0.0], [6.0, -10.0, 0.0], [-8.0, 0.0, 0.0], [0.0, 3.9, 0.0]]  # the last: 0.1 m short
    res, labels = _simulation_labels(scene, starts, SimulateOptions(dt=0.02, record=True))
    counts = {o: int(np.sum(res.outcome == o)) for o in Outcome}
    assert counts[Outcome.HORIZON] == 0 and counts[Outcome.EXITED] and counts[Outcome.COLLIDED]
    assert not any(lab.startswith("horizon") for lab in labels)
    assert f"exited ({counts[Outcome.EXITED]} runs drawn)" in labels
    assert f"collided ({counts[Outcome.COLLIDED]} runs drawn)" in labels
    assert "collision point" in labels
    assert "aircraft (tip: heading)" in labels
    assert labels[-3:] == ["obstacle", "initial set X0", "domain (x-y box)"]


def test_simulation_legend_lists_the_horizon_when_a_run_ends_that_way_and_no_collision_point_without_one():
    from uavcert.simulate import Outcome

    scene = make([])  # no obstacles: no ray hits anything, nothing collides
    res, labels = _simulation_labels(scene, [[0.0, -10.0, 0.0], [3.0, -10.0, 0.0]],
                                     SimulateOptions(dt=0.02, horizon=0.2, record=True))
    assert np.all(res.outcome == Outcome.HORIZON)
    assert labels[0] == "horizon (2 runs drawn)"
    assert not any(lab.startswith(("exited", "collided", "collision", "ray hitting", "obstacle")) for lab in labels)
    assert "ray, nothing within 25 m" in labels


def test_level_set_legend_names_the_scene_and_the_obstacles_carry_their_numbers_inside_the_view():
    from uavcert.figures import draw_scene, label_obstacles
    from uavcert.report import _level_legend

    plt = _plt()
    scene = make(CORRIDOR_WALLS, domain={"x": [-6.0, 6.0], "y": [-10.0, 10.0], "psi": [-1.3, 1.3]},
                 initial_set={"x": [-1.0, 1.0], "y": [-9.0, -7.0], "psi": [-0.2, 0.2]})
    fig, ax = plt.subplots(figsize=(7, 9))
    draw_scene(ax, scene)
    texts = label_obstacles(ax, scene)
    _level_legend(ax, [0, 1], True, False, scene=scene)
    assert _labels(ax) == ["B_0 = 0 (obstacle 0)", "B_1 = 0 (obstacle 1)", "max_i B_i = 0",
                           "certified (max_i B_i <= 0)", "true loop unsafe: none outside the obstacles here",
                           "obstacle (its number on it)", "initial set X0", "domain (x-y box)"]
    # The walls reach y = +-100 m: each number sits at the middle of the wall's visible part
    # (view x in [-7, 7], y in [-11, 11]), the left wall being obstacle 0.
    assert [t.get_text() for t in texts] == ["0", "1"]
    assert np.allclose([t.get_position() for t in texts], [[-6.0, 0.0], [6.0, 0.0]])
    assert all(t.get_clip_on() for t in texts)
    _no_overlap(fig, ax)
    assert all(t.get_fontsize() >= 9 for t in ax.get_legend().get_texts())
    assert all(t.get_fontsize() >= 9 for t in ax.get_xticklabels() + ax.get_yticklabels())
    plt.close(fig)


def test_an_obstacle_outside_the_view_gets_no_number():
    from uavcert.figures import draw_scene, label_obstacles

    plt = _plt()
    scene = make([SQUARE])
    fig, ax = plt.subplots()
    draw_scene(ax, scene)
    ax.set_xlim(2.0, 12.0)  # the square is at x in [-1, 1]
    assert label_obstacles(ax, scene) == []
    ax.set_xlim(0.0, 12.0)  # its right half shows: the number at the middle of that half
    (text,) = label_obstacles(ax, scene)
    assert np.allclose(text.get_position(), [0.5, 5.0])
    plt.close(fig)


def test_region_legend_names_only_the_kinds_of_tube_drawn():
    from types import SimpleNamespace

    from uavcert.region_report import _region_handles

    def labels(chains, seeded, scene, **shown):
        r = SimpleNamespace(chains=[SimpleNamespace(certified=c) for c in chains], seeded=seeded, scenario=scene)
        return [h.get_label() for h in _region_handles(r, 0.0, **shown)]

    empty, square = make([]), make([SQUARE])
    assert labels([True], [False], empty, some=False, cert=True, red=False, runs=True) == [
        "certified at psi = 0.00 rad", "true loop collides: nowhere here", "tubes of proved chains",
        "true-loop runs from certified states", "initial set X0", "domain (x-y box)"]
    got = labels([True, False, True], [True, False, False], square, some=True, cert=False, red=True, runs=False)
    assert got == ["certified at some heading", "true loop collides (psi = 0.00 rad)", "tubes of proved chains",
                   "tubes of chains seeded beyond X0", "tubes of unproved chains", "obstacle", "initial set X0",
                   "domain (x-y box)"]
    assert labels([False], [True], square, some=False, cert=False, red=False, runs=False)[:2] == [
        "true loop collides: nowhere outside the obstacles", "tubes of unproved chains"]


def test_the_corridor_figures_name_every_colour_they_draw(corridor_paper, monkeypatch, tmp_path):
    """level_sets.png and psi_x.png as written: the legends of the figures themselves (caught before saving)."""
    import uavcert.report as report

    v, _ = corridor_paper
    seen = {}
    save = report._save

    def keep(fig, plt, path, dpi=120):
        ax = fig.axes[0]
        seen[Path(path).name] = (_labels(ax), [t.get_text() for t in ax.texts])
        _no_overlap(fig, ax)
        return save(fig, plt, path, dpi)

    monkeypatch.setattr(report, "_save", keep)
    report.plot_level_sets(v, tmp_path / "level_sets.png", grid=61, truth_grid=9)
    report.plot_level_set_field(v, tmp_path / "psi_x.png", grid=61)
    labels, texts = seen["level_sets.png"]
    assert {"max_i B_i = 0", "certified (max_i B_i <= 0)", "obstacle (its number on it)", "initial set X0",
            "domain (x-y box)"} <= set(labels)
    assert sorted(texts) == ["0", "1"]
    labels, _ = seen["psi_x.png"]
    assert labels[:2] == ["certified (max_i B_i <= 0)", "max_i B_i = 0"]
    assert labels[2].startswith("model field")


def test_a_legend_below_a_short_axes_clears_its_x_label():
    """On a wide, short figure (a region figure of a short domain) the legend starts below the x label."""
    from matplotlib.patches import Patch

    from uavcert.figures import draw_scene, legend_below

    plt = _plt()
    scene = make([], domain={"x": [-12.0, 12.0], "y": [-12.0, -2.0], "psi": [-1.3, 1.3]})
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    draw_scene(ax, scene)
    legend_below(ax, [Patch(color="C0", label=f"entry {i}") for i in range(8)])
    _no_overlap(fig, ax)
    plt.close(fig)
