"""Where the MPS particles sit and what they hold: the paper's layout and the midway one
(``particle_layout``), the half-spacing surface pressure (``surface_pressure``), and the initial
water a lattice holds against the case's (docs/mps.md, "Tanks of one's own")."""

from __future__ import annotations

import math

import numpy as np
import pytest

from workbench.execution.runner import run_case
from workbench.model.case import load_case
from workbench.solvers.mps import operators
from workbench.solvers.mps.kernels import HIGHER_ORDER, NONSINGULAR, laplacian_weights
from workbench.solvers.mps.particles import DUMMY, WALL, build_particles
from workbench.solvers.mps.simulation import Simulation
from workbench.solvers.registry import get_solver
from workbench.verification.checks import CHECKS

#: the two settings of the midway water (mps-enhanced; measured, not its defaults)
MIDWAY = {"particle_layout": "midway", "surface_pressure": "half_spacing"}


def test_the_midway_layout_puts_the_fluid_on_the_cell_centres_and_the_walls_half_a_spacing_out():
    case, l0 = load_case("case1"), 0.006
    paper = build_particles(case, l0)
    midway = build_particles(case, l0, 1, 2, "midway")
    assert paper.n_fluid == 3980  # the paper's layout: build_particles' default, the paper's schemes'
    assert get_solver("mps").resolve_settings(case, {}, "default").get("particle_layout") is None
    assert get_solver("mps-enhanced").resolve_settings(case, {}, "default")["particle_layout"] == "wall_lines"
    assert midway.n_fluid == 4000  # 200 x 20 cells that tile the 1.2 m x 0.12 m layer exactly
    assert midway.n_fluid * l0 * l0 == pytest.approx(case.water.area, rel=1e-12)
    fluid = midway.pos[: midway.n_fluid]
    assert fluid[:, 0].min() == pytest.approx(l0 / 2) and fluid[:, 0].max() == pytest.approx(1.2 - l0 / 2)
    assert fluid[:, 1].min() == pytest.approx(l0 / 2) and fluid[:, 1].max() == pytest.approx(0.12 - l0 / 2)
    wall = midway.pos[midway.kind == WALL]
    assert wall[:, 0].min() == pytest.approx(-l0 / 2) and wall[:, 1].min() == pytest.approx(-l0 / 2)
    assert wall[:, 0].max() == pytest.approx(1.2 + l0 / 2)
    dummy = midway.pos[midway.kind == DUMMY]
    assert dummy[:, 1].min() == pytest.approx(-2.5 * l0)  # two dummy outlines behind the wall one
    # the first fluid row is one spacing from the wall row, as on the paper's layout
    assert np.min(np.hypot(*(fluid[:, None, :] - wall[None, :, :]).transpose(2, 0, 1))) == pytest.approx(l0)
    with pytest.raises(ValueError, match="midway"):
        build_particles(case, l0, 1, 2, "staggered")


def test_surface_normals_and_the_half_spacing_pressure_of_a_flat_surface():
    """The top row of a lattice block: its normal is straight up, and under gravity its Dirichlet
    value is rho g l0 / 2; a surface facing down (the block's bottom row) and a lone particle get 0."""
    from workbench.solvers.mps.neighbours import VerletLists

    l0, re = 0.01, 2.1 * 0.01
    i, j = np.meshgrid(np.arange(9), np.arange(5), indexing="ij")
    pos = np.ascontiguousarray(np.vstack([np.column_stack([i.ravel(), j.ravel()]) * l0 + 0.1, [[0.5, 0.5]]]))
    n = len(pos)
    lists = VerletLists((0.0, 0.0, 0.6, 0.6), n, n, re, re, 0.0)
    lists.update(pos)
    surface = np.zeros(n, np.bool_)
    top = np.isclose(pos[:, 1], 0.14) & np.isclose(pos[:, 0], 0.14)
    bottom = np.isclose(pos[:, 1], 0.10) & np.isclose(pos[:, 0], 0.14)
    surface[top | bottom] = True
    surface[-1] = True
    normals = np.zeros((n, 2))
    operators.surface_normals(pos, surface, lists.short_start, lists.short_nbr, n, re, NONSINGULAR, normals)
    assert normals[top][0] == pytest.approx([0.0, 1.0], abs=1e-12)
    assert normals[bottom][0] == pytest.approx([0.0, -1.0], abs=1e-12)
    assert np.all(normals[-1] == 0.0) and np.all(normals[~surface] == 0.0)
    p_s = np.full(n, -1.0)
    g = np.array([[0.0, -9.81]])
    operators.half_spacing_surface_pressure(normals, g, surface, n, 1000.0, l0 / 2, p_s)
    assert p_s[top][0] == pytest.approx(1000.0 * 9.81 * l0 / 2, rel=1e-12)
    assert p_s[bottom][0] == 0.0 and p_s[-1] == 0.0 and np.all(p_s[~surface] == 0.0)
    # a per-particle body force (a rolled tank): the same value from each particle's own force
    per = np.tile(g, (n, 1))
    operators.half_spacing_surface_pressure(normals, per, surface, n, 1000.0, l0 / 2, p_s)
    assert p_s[top][0] == pytest.approx(1000.0 * 9.81 * l0 / 2, rel=1e-12)


def test_known_surface_pressures_move_to_their_neighbours_right_hand_side():
    """b_i += c sum_j w_ij p_j over surface neighbours j (dummies and zero values add nothing)."""
    from workbench.solvers.mps.neighbours import VerletLists

    re = 2.1 * 0.01
    pos = np.ascontiguousarray([[0.1, 0.1], [0.1, 0.11], [0.115, 0.1], [0.1, 0.085]])
    kind = np.array([0, 0, 0, DUMMY], np.int8)
    surface = np.array([False, True, True, True])
    lists = VerletLists((0.0, 0.0, 0.3, 0.3), 4, 3, re, re, 0.0)
    lists.update(pos)
    p_s = np.array([0.0, 50.0, 20.0, 99.0])
    b = np.array([1.0, 0.0, 0.0, 0.0])
    operators.lift_surface_pressure(pos, kind, surface, lists.long_start, lists.long_nbr, 4, re, NONSINGULAR, 3.0,
                                    p_s, b, HIGHER_ORDER)
    w = laplacian_weights(np.array([0.01, 0.015]), re, NONSINGULAR, HIGHER_ORDER)
    assert b[0] == pytest.approx(1.0 + 3.0 * (w[0] * 50.0 + w[1] * 20.0), rel=1e-12)
    assert np.all(b[1:] == 0.0)  # surface rows keep their own value


def test_the_midway_layout_with_the_half_spacing_surface_holds_the_hydrostatic_pressure(runs_root):
    """The hydrostatic check's tank at its 10 mm, 1 s, with both settings: every wall probe within
    1.5 % of rho g (h - y) (measured: 0.79-1.35 % over four members, the paper's layout 1.07-1.50 %),
    the bottom probe included, whose wall particles sit half a spacing below the floor (their pressure
    is carried to the wall surface). Either setting alone misplaces the surface by half a spacing:
    the midway layout alone reads 7.0-7.5 % low, the surface pressure alone 8.7-9.6 % high."""
    check = CHECKS["hydrostatic"]
    case = check.case()
    rec = run_case(case, "mps-enhanced", {"resolution": check.spacing, **MIDWAY}, profile="quick",
                   runs_root=runs_root, show_progress=False).record
    m = check.measure(case, rec)
    assert m.value is not None and m.value < 1.5, m.details
    assert rec.meta["details"]["initial_water"]["error_pct"] == pytest.approx(0.0, abs=1e-9)


def test_the_initial_water_a_lattice_holds_is_recorded_and_warned_about():
    """spheric10's 93 mm at 12 mm: 7 rows (84 mm) and 74 columns on the paper's layout, 8 rows and 75
    columns on the midway one; the figures are whole rows and columns times l0^2 against L h."""
    case = load_case("spheric10")
    solver = get_solver("mps-enhanced")
    for layout, columns, rows in (("wall_lines", 74, 7), ("midway", 75, 8)):
        settings = solver.resolve_settings(case, {"particle_layout": layout, "resolution": 0.012}, "quick")
        sim = Simulation(case, settings, solver.scheme_for(settings))
        water = sim.initial_water()
        expected = 100.0 * (columns * rows * 0.012**2 / (0.9 * 0.093) - 1.0)
        assert sim.n_fluid == columns * rows and water["error_pct"] == pytest.approx(expected, abs=1e-3)
        assert water["layout"] == layout
    assert math.isclose(expected, 3.2258, abs_tol=1e-3)


def test_the_report_marks_a_run_whose_water_is_off():
    from workbench.report.build import _water_held

    assert _water_held({"details": {"initial_water": {"error_pct": -10.882}}}) == {"water": "-10.9 %",
                                                                                  "water_off": True}
    assert _water_held({"details": {"initial_water": {"error_pct": -0.5}}}) == {"water": "-0.5 %", "water_off": False}
    assert _water_held({"details": {}}) == {"water": "-", "water_off": False}  # a solver that does not record it


def test_the_default_spacing_of_a_layer_divides_its_depth_into_whole_rows():
    """Without --resolution a layer gets the spacing nearest to the profile's that divides its depth:
    spheric10's 93 mm as 16 and 8 rows (5.8125, 11.625 mm; the paper's layout then holds 8 rows of 76
    columns at 11.625 mm, -1.8 % of the water, against -10.9 % at 12 mm), case1's 0.12 m at 6 and
    12 mm as before; a water column (no depth) keeps the profile's spacing."""
    from workbench.solvers.mps.solver import default_resolution

    spheric = load_case("spheric10")
    assert default_resolution(spheric, "default") == pytest.approx(0.093 / 16, rel=1e-9)
    assert default_resolution(spheric, "quick") == pytest.approx(0.093 / 8, rel=1e-9)
    assert default_resolution(load_case("case1"), "default") == 0.006
    assert default_resolution(load_case("case1"), "quick") == 0.012
    assert default_resolution(CHECKS["dam_break"].case(), "quick") == 0.012
    solver = get_solver("mps")
    settings = solver.resolve_settings(spheric, {}, "quick")
    sim = Simulation(spheric, settings, solver.scheme_for(settings))
    assert sim.n_fluid == 8 * 76
    assert sim.initial_water()["error_pct"] == pytest.approx(100 * (8 * 76 * (0.093 / 8) ** 2 / 0.0837 - 1), abs=1e-3)
    assert abs(sim.initial_water()["error_pct"]) < 2.0


def test_the_one_call_surface_values_equal_the_three_operators():
    """`surface_dirichlet_values` (what a step calls) against normals + values + the rows' own lift,
    on case1's particles at 12 mm with the top row as the surface: the same b to round-off."""
    from workbench.solvers.mps.kernels import lattice_constants
    from workbench.solvers.mps.neighbours import VerletLists

    case, l0 = load_case("case1"), 0.012
    ps = build_particles(case, l0, 1, 2, "midway")
    lat = lattice_constants(l0, 2.1, 2.1, NONSINGULAR, HIGHER_ORDER)
    lists = VerletLists((-0.1, -0.1, 1.3, 0.7), ps.n_rows, ps.n_fluid, lat.re_density, lat.re_laplacian, 0.0)
    lists.update(ps.pos)
    surface = np.zeros(ps.n_rows, np.bool_)
    surface[: ps.n_fluid] = ps.pos[: ps.n_fluid, 1] > 0.12 - l0
    force = np.array([[0.3, -9.81]])
    b0 = np.linspace(0.0, 1.0, ps.n_rows)
    one, normals, p_s = b0.copy(), np.zeros((ps.n_fluid, 2)), np.zeros(ps.n_rows)
    operators.surface_dirichlet_values(ps.pos, ps.kind, surface, lists.short_start, lists.short_nbr, lists.long_start,
                                       lists.long_nbr, ps.n_fluid, ps.n_rows, lat.re_density, lat.re_laplacian,
                                       NONSINGULAR, HIGHER_ORDER, 2.0, 7.0, 1000.0, l0 / 2, force, normals, p_s, one)
    three, normals3, p_s3 = b0.copy(), np.zeros((ps.n_fluid, 2)), np.zeros(ps.n_rows)
    operators.surface_normals(ps.pos, surface, lists.short_start, lists.short_nbr, ps.n_fluid, lat.re_density,
                              NONSINGULAR, normals3)
    operators.half_spacing_surface_pressure(normals3, force, surface, ps.n_fluid, 1000.0, l0 / 2, p_s3)
    three[surface] = 7.0 * p_s3[surface]
    operators.lift_surface_pressure(ps.pos, ps.kind, surface, lists.long_start, lists.long_nbr, ps.n_rows,
                                    lat.re_laplacian, NONSINGULAR, 2.0, p_s3, three, HIGHER_ORDER)
    assert np.count_nonzero(p_s3) > 50 and np.all(p_s == p_s3)
    assert np.abs(one - b0).max() > 1.0  # the lift did something
    np.testing.assert_allclose(one, three, rtol=1e-12, atol=1e-9)


def test_the_surface_values_from_the_neighbourhood_sums_equal_those_from_the_positions():
    """What a step uses (Eq. (13)'s sum and the pair weights that `neighbourhood_sums` kept) against
    `surface_dirichlet_values` from the positions, on case1's midway lattice at 12 mm with its top row
    as the surface and the lattice slightly disturbed, under a tilted body force."""
    from workbench.solvers.mps.kernels import lattice_constants
    from workbench.solvers.mps.neighbours import VerletLists

    case, l0 = load_case("case1"), 0.012
    ps = build_particles(case, l0, 1, 2, "midway")
    pos = ps.pos.copy()
    pos[: ps.n_fluid] += np.random.default_rng(3).uniform(-0.05, 0.05, (ps.n_fluid, 2)) * l0
    lat = lattice_constants(l0, 2.1, 2.1, NONSINGULAR, HIGHER_ORDER)
    lists = VerletLists((-0.1, -0.1, 1.3, 0.7), ps.n_rows, ps.n_fluid, lat.re_density, lat.re_laplacian, 0.0)
    lists.update(pos)
    n = ps.n_rows
    out = {k: np.zeros(n) for k in ("n", "norm", "div", "rate")}
    wet, weights, vector = np.zeros(n, np.bool_), np.empty(len(lists.short_nbr)), np.zeros((n, 2))
    operators.neighbourhood_sums(pos, np.zeros_like(pos), ps.kind, lists.short_start, lists.short_nbr, n,
                                 lat.re_density, NONSINGULAR, lat.n0, True, False, False, out["n"], out["norm"],
                                 out["div"], out["rate"], wet, weights, lat.re_laplacian, HIGHER_ORDER, vector)
    surface = np.zeros(n, np.bool_)
    surface[: ps.n_fluid] = ps.pos[: ps.n_fluid, 1] > 0.12 - l0
    force = np.array([[0.8, -9.81]])
    b0 = np.linspace(0.0, 1.0, n)
    sums, p_sums = b0.copy(), np.zeros(n)
    operators.surface_dirichlet_values_from_sums(vector, ps.kind, surface, lists.short_start, lists.short_nbr,
                                                 ps.n_fluid, n, weights, 2.0, 7.0, 1000.0, l0 / 2, force, p_sums, sums)
    direct, p_direct = b0.copy(), np.zeros(n)
    operators.surface_dirichlet_values(pos, ps.kind, surface, lists.short_start, lists.short_nbr, lists.long_start,
                                       lists.long_nbr, ps.n_fluid, n, lat.re_density, lat.re_laplacian, NONSINGULAR,
                                       HIGHER_ORDER, 2.0, 7.0, 1000.0, l0 / 2, force, np.zeros((ps.n_fluid, 2)),
                                       p_direct, direct)
    assert np.count_nonzero(p_direct) > 50
    np.testing.assert_allclose(p_sums, p_direct, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(sums, direct, rtol=1e-12, atol=1e-9)
