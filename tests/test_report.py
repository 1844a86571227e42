"""The true-loop shading of the level-set figures (uavcert.report.true_outcome_slice)."""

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
