"""torchprox.proxemic_layer: the port of ROS social_navigation_layers' ProxemicLayer, checked cell
for cell against a plain-Python transcription of ``ProxemicLayer::updateCosts``."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from torchprox.costmap import Grid
from torchprox.errors import InvalidInputError
from torchprox.proxemic_layer import ProxemicLayer

LN = math.log(10.0 / 77.0)


# ----------------------------------------------------------------------------------------------
# Scalar reference: the C++ loops of proxemic_layer.cpp, line by line, with math functions.
# ----------------------------------------------------------------------------------------------

def _ref_gaussian(x, y, x0, y0, A, varx, vary, skew):
    dx, dy = x - x0, y - y0
    h = math.sqrt(dx * dx + dy * dy)
    angle = math.atan2(dy, dx)
    mx = math.cos(angle - skew) * h
    my = math.sin(angle - skew) * h
    f1, f2 = mx ** 2.0 / (2.0 * varx), my ** 2.0 / (2.0 * vary)
    return A * math.exp(-(f1 + f2))


def _ref_get_radius(cutoff, A, var):
    return math.sqrt(-2 * var * math.log(cutoff / A))


def _ref_shortest_angular_distance(frm, to):  # angles.h (>= 1.9.13 / 1.12.3): normalize_angle(to - from)
    result = math.fmod((to - frm) + math.pi, 2 * math.pi)
    return result + math.pi if result <= 0 else result - math.pi


def _c_int(v):  # C++ (int) of a double: truncation toward zero, also for negatives
    return int(v)


def reference(people, grid, amplitude=77.0, covar=0.25, factor_=5.0, cutoff=10.0):
    """The costmap as updateCosts paints a zero map, update window = whole map; [my][mx] lists."""
    size_y, size_x = grid.shape
    origin_x, origin_y = grid.origin
    res = grid.resolution
    cost = [[0] * size_x for _ in range(size_y)]
    min_i, min_j, max_i, max_j = 0, 0, size_x, size_y
    if len(people) == 0 or cutoff >= amplitude:
        return np.array(cost, dtype=np.uint8)
    for person in people:
        px, py, vxx, vyy = (float(v) for v in person[:4])
        angle = math.atan2(vyy, vxx)
        mag = math.sqrt(vxx ** 2 + vyy ** 2)
        factor = 1.0 + mag * factor_
        base = _ref_get_radius(cutoff, amplitude, covar)
        point = _ref_get_radius(cutoff, amplitude, covar * factor)
        width = max(1, _c_int((base + point) / res))
        height = max(1, _c_int((base + point) / res))
        cx, cy = px, py
        if math.sin(angle) > 0:
            oy = cy - base
        else:
            oy = cy + (point - base) * math.sin(angle) - base
        if math.cos(angle) >= 0:
            ox = cx - base
        else:
            ox = cx + (point - base) * math.cos(angle) - base
        dx = _c_int((ox - origin_x) / res)
        dy = _c_int((oy - origin_y) / res)
        start_x, start_y, end_x, end_y = 0, 0, width, height
        if dx < 0:
            start_x = -dx
        elif dx + width > size_x:
            end_x = max(0, size_x - dx)
        if start_x + dx < min_i:
            start_x = min_i - dx
        if end_x + dx > max_i:
            end_x = max_i - dx
        if dy < 0:
            start_y = -dy
        elif dy + height > size_y:
            end_y = max(0, size_y - dy)
        if start_y + dy < min_j:
            start_y = min_j - dy
        if end_y + dy > max_j:
            end_y = max_j - dy
        bx, by = ox + res / 2, oy + res / 2
        for i in range(start_x, end_x):
            for j in range(start_y, end_y):
                old_cost = cost[j + dy][i + dx]
                x, y = bx + i * res, by + j * res
                ma = math.atan2(y - cy, x - cx)
                diff = _ref_shortest_angular_distance(angle, ma)
                if abs(diff) < math.pi / 2:
                    a = _ref_gaussian(x, y, cx, cy, amplitude, covar * factor, covar, angle)
                else:
                    a = _ref_gaussian(x, y, cx, cy, amplitude, covar, covar, 0)
                if a < cutoff:
                    continue
                cost[j + dy][i + dx] = max(int(a), old_cost)  # (unsigned char) a truncates
    return np.array(cost, dtype=np.uint8)


def _check(people, grid, **params):
    got = ProxemicLayer(**params).costmap_2d(np.asarray(people, dtype=np.float64).reshape(-1, 4), grid)
    want = reference(people, grid, **{k: v for k, v in
                                      (("amplitude", params.get("amplitude", 77.0)),
                                       ("covar", params.get("covariance", 0.25)),
                                       ("factor_", params.get("factor", 5.0)),
                                       ("cutoff", params.get("cutoff", 10.0)))})
    assert got.dtype == np.uint8 and got.shape == grid.shape
    np.testing.assert_array_equal(got, want)
    return got


RESOLUTIONS = [0.05, 0.1]


def _grid(res, origin=(0.0, 0.0)):
    return Grid.from_size(origin, (4.0, 3.0), res)  # 4 m x 3 m


# ----------------------------------------------------------------------------------------------
# Against the reference
# ----------------------------------------------------------------------------------------------

@pytest.mark.parametrize("res", RESOLUTIONS)
def test_standing_person(res):
    got = _check([(2.0, 1.5, 0.0, 0.0)], _grid(res))
    assert got.max() > 70
    _check([(2.0, 1.5, -0.0, 0.0)], _grid(res))  # atan2(0, -0) = pi: still isotropic


@pytest.mark.parametrize("res", RESOLUTIONS)
@pytest.mark.parametrize("deg", [0, 30, 90, 120, 180, -150, -90, -45, 45, 135])
def test_walker_every_direction(res, deg):
    # covers sin(angle) > 0 / <= 0 and cos(angle) >= 0 / < 0, axes included
    v = (math.cos(math.radians(deg)), math.sin(math.radians(deg)))
    if deg in (90, -90):
        v = (0.0, math.copysign(1.0, deg))
    if deg == 180:
        v = (-1.0, 0.0)
    got = _check([(2.0, 1.5, 0.8 * v[0], 0.8 * v[1])], _grid(res))
    assert got.max() > 70


@pytest.mark.parametrize("res", RESOLUTIONS)
@pytest.mark.parametrize("person", [
    (0.1, 0.1, -0.7, -0.7), (3.9, 2.9, 0.7, 0.7), (0.2, 2.8, -0.5, 0.9), (3.8, 0.2, 0.9, -0.5),  # corners
    (-0.5, 1.5, 1.0, 0.0), (4.5, 1.5, -1.0, 0.0), (2.0, -0.5, 0.0, 1.0), (2.0, 3.5, 0.0, -1.0),  # beyond edges
    (-0.95, 1.5, 0.0, 0.0), (4.9, 1.5, 0.0, 0.0),  # only a sliver inside
    (-10.0, -10.0, 0.5, 0.5), (20.0, 1.0, -0.3, 0.0), (2.0, 40.0, 0.0, 0.0),  # windows wholly outside
])
def test_edges(res, person):
    got = _check([person], _grid(res))
    if abs(person[0]) >= 10 or abs(person[1]) >= 10:
        assert not got.any()


def test_window_origin_left_of_map_truncates_toward_zero():
    # ox - x0 = -0.4 cells: C++ (int) gives dx = 0, floor would give -1 (the whole pattern one cell over)
    grid = Grid((0.0, 0.0), (30, 40), 0.1)
    base = math.sqrt(-2 * 0.25 * LN)
    got = _check([(base - 0.04, 1.5, 0.0, 0.0)], grid)
    assert got.any()


@pytest.mark.parametrize("res", RESOLUTIONS)
def test_overlapping_people_take_the_max(res):
    people = [(1.8, 1.5, 0.5, 0.0), (2.2, 1.5, -0.5, 0.1), (2.0, 1.9, 0.0, -1.2)]
    grid = _grid(res)
    got = _check(people, grid)
    layer = ProxemicLayer()
    singles = np.stack([layer.costmap_2d(np.array([p]), grid) for p in people])
    np.testing.assert_array_equal(got, singles.max(0))
    assert got.max() <= 77


@pytest.mark.parametrize("res", RESOLUTIONS)
def test_non_zero_origin(res):
    grid = Grid.from_size((-3.21, 1.73), (4.0, 3.0), res)
    _check([(-1.0, 3.2, 0.6, -0.3), (0.3, 2.0, -0.4, -0.9), (-3.3, 4.8, 0.0, 0.0)], grid)


def test_other_parameters():
    grid = _grid(0.1)
    people = [(2.0, 1.5, 0.5, 0.5), (1.0, 1.0, -1.0, 0.2)]
    _check(people, grid, amplitude=200.0, covariance=0.4, factor=2.0, cutoff=3.0)
    _check(people, grid, amplitude=254.0, covariance=0.1, factor=0.0, cutoff=1.0)


@settings(max_examples=30, deadline=None)
@given(
    people=st.lists(st.tuples(st.floats(-1.5, 5.5), st.floats(-1.5, 4.5), st.floats(-1.5, 1.5), st.floats(-1.5, 1.5)),
                    max_size=3),
    res=st.sampled_from(RESOLUTIONS),
    origin=st.tuples(st.floats(-2.0, 2.0), st.floats(-2.0, 2.0)),
)
def test_random_people_match_reference(people, res, origin):
    grid = Grid(origin, (round(2.0 / res), round(3.0 / res)), res)  # 3 m x 2 m
    shifted = [(x + origin[0], y + origin[1], vx, vy) for x, y, vx, vy in people]
    _check(shifted, grid)


# ----------------------------------------------------------------------------------------------
# Hand-computed values
# ----------------------------------------------------------------------------------------------

def test_standing_person_hand_values():
    grid = Grid((0.0, 0.0), (40, 50), 0.1)
    cx, cy = 2.5, 2.0
    got = ProxemicLayer().costmap_2d(np.array([[cx, cy, 0.0, 0.0]]), grid)
    base = math.sqrt(-2 * 0.25 * LN)  # 1.0102 m
    assert base == pytest.approx(1.0102, abs=1e-4)
    # window corner ox = cx - base = 1.4898 -> dx = int(14.898) = 14; column c is evaluated at the lattice
    # point ox + (c - 14 + 0.5) * 0.1, which for c = 24 is cx + 0.0398 (not the cell centre 2.45); rows alike, dy = 9
    e = (cx - base) + (24 - 14 + 0.5) * 0.1 - cx
    assert e == pytest.approx(0.0398, abs=1e-4)

    def hand(k, m):  # column 24 + k, row 19 + m
        d2 = (e + 0.1 * k) ** 2 + (e + 0.1 * m) ** 2
        return 77 * math.exp(-d2 / (2 * 0.25))

    assert hand(0, 0) == pytest.approx(76.51, abs=0.01)
    assert got[19, 24] == 76 == got.max()  # not 77: the lattice misses the centre by 0.04 m per axis
    for k in range(-12, 13):
        a = hand(k, 0)
        want = int(a) if a >= 10 else 0
        assert got[19, 24 + k] == want, k
        assert got[19 + k, 24] == want, k  # same along y
    assert got[19, 24 + 5] == int(77 * math.exp(-((e + 0.5) ** 2 + e ** 2) / 0.5)) == 42
    assert got[19, 24 + 9] == int(hand(9, 0)) == 13 and got[19, 24 - 10] == int(hand(-10, 0)) == 12
    assert got[9, 14] == 0 and hand(-10, -10) < 10  # the window's corner cell: Gaussian below the cutoff
    assert not got[:, :14].any() and not got[:9, :].any()  # outside the window


def test_walker_front_and_back_reach():
    res = 0.05
    grid = Grid((0.0, 0.0), (60, 120), res)
    cx, cy = 2.0, 1.5
    got = ProxemicLayer().costmap_2d(np.array([[cx, cy, 1.0, 0.0, 0.0, 0.0, 1.0]]), grid)
    base = math.sqrt(-2 * 0.25 * LN)
    point = math.sqrt(-2 * 1.5 * LN)  # get_radius(10, 77, 0.25 * (1 + 5 * 1))
    assert point == pytest.approx(2.47, abs=0.01) and base == pytest.approx(1.01, abs=0.01)
    ox, oy = cx - base, cy - base  # cos(0) >= 0 and sin(0) <= 0: both corners at -base
    dx, dy = int(ox / res), int(oy / res)
    row = min(range(grid.shape[0]), key=lambda r: abs(oy + (r - dy + 0.5) * res - cy))  # lattice row nearest cy
    cols = np.flatnonzero(got[row])
    ahead = ox + (cols.max() - dx + 0.5) * res - cx  # lattice x of the last painted cell ahead
    behind = cx - (ox + (cols.min() - dx + 0.5) * res)
    assert base - res <= behind <= base
    # ahead, the Gaussian reaches 10 at ~point, but the window is (int)((base + point) / res) = 69 cells wide
    # from ox, so its last lattice point is ox + 68.5 res = cx + 2.415: the source cuts the front reach by up
    # to 1.5 cells (a partial cell truncated, plus the half-cell lattice offset)
    width = int((base + point) / res)
    assert width == 69 and cols.max() == dx + width - 1
    assert point - 1.5 * res <= ahead <= point
    assert ahead == pytest.approx(2.415, abs=1e-3) and behind == pytest.approx(0.985, abs=1e-3)


# ----------------------------------------------------------------------------------------------
# Units, interface, bad input
# ----------------------------------------------------------------------------------------------

@pytest.mark.parametrize("A", [1.0, 2.5])
def test_cost_map_scaling_and_head_ignored(A):
    grid = _grid(0.1)
    people = torch.tensor([[2.0, 1.5, 0.5, 0.2, 0.3, 1.0, 0.5], [1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0]],
                          dtype=torch.float64)
    layer = ProxemicLayer(scale_amplitude=A)
    raw = layer.costmap_2d(people, grid)
    np.testing.assert_array_equal(raw, layer.costmap_2d(people[:, :4].numpy(), grid))  # extra columns ignored
    got = layer.cost_map(people, np.array([0.0, 1.5]), grid)
    assert got.dtype == np.float64 and got.shape == grid.shape
    np.testing.assert_array_equal(got, raw.astype(np.float64) * A / 252.0)
    np.testing.assert_array_equal(got, layer.cost_map(people, (30.0, -7.0), grid))
    assert got.max() == pytest.approx(raw.max() * A / 252.0) and raw.max() <= 77


def test_no_people_gives_zeros():
    grid = _grid(0.1)
    for people in (np.zeros((0, 7)), np.zeros((0, 4)), [], torch.zeros(0, 7)):
        got = ProxemicLayer().costmap_2d(people, grid)
        assert got.shape == grid.shape and got.dtype == np.uint8 and not got.any()


@pytest.mark.parametrize("amplitude, cutoff", [(10.0, 10.0), (50.0, 60.0)])
def test_cutoff_at_or_above_amplitude_gives_zeros(amplitude, cutoff):
    layer = ProxemicLayer(amplitude=amplitude, cutoff=cutoff)
    assert not layer.costmap_2d(np.array([[2.0, 1.5, 0.0, 0.0]]), _grid(0.1)).any()


@pytest.mark.parametrize("field, value", [
    ("amplitude", 0.0), ("amplitude", -1.0), ("amplitude", 255.0), ("amplitude", float("nan")), ("amplitude", True),
    ("covariance", 0.0), ("covariance", -0.1), ("covariance", float("inf")),
    ("factor", -0.5), ("factor", float("inf")), ("factor", "5"),
    ("cutoff", 0.5), ("cutoff", 254.5), ("cutoff", float("nan")),
    ("scale_amplitude", 0.0), ("scale_amplitude", -1.0), ("scale_amplitude", float("inf")),
])
def test_bad_fields(field, value):
    with pytest.raises(InvalidInputError, match=f"ProxemicLayer.{field}"):
        ProxemicLayer(**{field: value})


@pytest.mark.parametrize("people", [
    [[2.0, float("nan"), 0.0, 0.0]], [[2.0, 1.0, float("inf"), 0.0]], [[2.0, 1.0, 0.0]], [2.0, 1.0, 0.0, 0.0],
    np.zeros((1, 1, 4)), "people",
])
def test_bad_people(people):
    with pytest.raises(InvalidInputError, match="people"):
        ProxemicLayer().costmap_2d(people, _grid(0.1))


def test_bad_grid_and_absurd_speed():
    with pytest.raises(InvalidInputError, match="grid"):
        ProxemicLayer().costmap_2d([[1.0, 1.0, 0.0, 0.0]], (0.0, 0.0))
    with pytest.raises(InvalidInputError, match=r"people\[0\]"):
        ProxemicLayer().costmap_2d([[1.0, 1.0, 1e300, 0.0]], _grid(0.1))
