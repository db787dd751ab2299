"""Selection state and click-to-subplot mapping, without a window."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from workbench.evolve.selection import Selection, grid_shape, subplot_at, subplot_index, subplot_rect


def test_click_order_is_ranking_and_badges():
    s = Selection(20)
    assert [s.toggle(i) for i in (7, 3, 19)] == [1, 2, 3]
    assert s.ranking == [7, 3, 19]
    assert s.badges() == {7: 1, 3: 2, 19: 3}
    assert s.badge(0) is None and s.badge(19) == 3
    assert s.toggle(7) is None  # click again: unchoose, the others move up
    assert s.ranking == [3, 19] and s.badge(3) == 1 and s.badge(19) == 2
    assert s.toggle(7) == 3  # re-chosen: goes to the end
    s.clear()
    assert s.ranking == [] and len(s) == 0


def test_choose_is_idempotent_and_unchoose_of_unchosen_is_noop():
    s = Selection(5, [2])
    assert s.choose(2) == 1 and s.ranking == [2]
    s.unchoose(4)
    assert s.ranking == [2] and 2 in s and 4 not in s


@pytest.mark.parametrize("bad", [-1, 5, 1.5, True])
def test_out_of_range_is_refused(bad):
    s = Selection(5)
    with pytest.raises(IndexError):
        s.toggle(bad)
    assert s.ranking == []


def test_ranking_returns_a_copy():
    s = Selection(3, [0, 1])
    s.ranking.append(2)
    assert s.ranking == [0, 1]


@settings(max_examples=60, deadline=None)
@given(st.lists(st.integers(0, 9), max_size=40))
def test_toggle_matches_a_model(clicks):
    # Model: a chosen index leaves on its second click; order is first-click order.
    s = Selection(10)
    model: list[int] = []
    for c in clicks:
        s.toggle(c)
        if c in model:
            model.remove(c)
        else:
            model.append(c)
    assert s.ranking == model
    assert sorted(s.badges().values()) == list(range(1, len(model) + 1))


@pytest.mark.parametrize(("n", "shape"), [(1, (1, 1)), (6, (2, 3)), (20, (4, 5)), (100, (10, 10)), (12, (3, 4))])
def test_grid_shape(n, shape):
    assert grid_shape(n) == shape
    rows, cols = grid_shape(n)
    assert rows * cols >= n and (rows - 1) * cols < n


def test_subplot_at_corners_and_outside():
    size, shape = (1000, 800), (4, 5)
    assert subplot_at(0, 799, size, shape) == (0, 0)  # top-left pixel (y up)
    assert subplot_at(999, 0, size, shape) == (3, 4)  # bottom-right pixel
    assert subplot_at(199.9, 600, size, shape) == (0, 0)
    assert subplot_at(200, 600, size, shape) == (0, 1)
    assert subplot_at(0, 599.9, size, shape) == (1, 0)
    assert subplot_at(-1, 5, size, shape) is None
    assert subplot_at(5, 800, size, shape) is None
    assert subplot_index(999, 0, size, shape) == 19


@settings(max_examples=80, deadline=None)
@given(
    st.integers(1, 10), st.integers(1, 10), st.integers(37, 1500), st.integers(37, 1500),
    st.floats(0, 1, exclude_max=True), st.floats(0, 1, exclude_max=True),
)
def test_subplot_at_agrees_with_subplot_rect(rows, cols, width, height, fx, fy):
    x, y = fx * width, fy * height
    row, col = subplot_at(x, y, (width, height), (rows, cols))
    x0, y0, x1, y1 = subplot_rect(row, col, (width, height), (rows, cols))
    assert x0 <= x < x1 + 1e-9 and y0 <= y < y1 + 1e-9


def test_every_subplot_of_a_10x10_pyvista_grid_maps_back():
    # The layout PyVista gives its renderers must be the one subplot_at assumes: the centre
    # and the four inner corners of every viewport map back to that subplot.
    import pyvista as pv

    plotter = pv.Plotter(shape=(10, 10), off_screen=True, window_size=(1003, 797), border=False)
    try:
        width, height = 1003, 797
        for row in range(10):
            for col in range(10):
                plotter.subplot(row, col)
                vx0, vy0, vx1, vy1 = plotter.renderer.GetViewport()
                for fx, fy in [(0.5, 0.5), (0.02, 0.02), (0.98, 0.02), (0.02, 0.98), (0.98, 0.98)]:
                    x = (vx0 + fx * (vx1 - vx0)) * width
                    y = (vy0 + fy * (vy1 - vy0)) * height
                    assert subplot_at(x, y, (width, height), (10, 10)) == (row, col)
    finally:
        plotter.close()
