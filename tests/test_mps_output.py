"""MPS snapshots (workbench/solvers/mps/output.py): the particle VTU and the free-surface polylines.

The free surface is the iso-line 1/2 of a kernel-smoothed colour function of the fluid particles
(radius COLOUR_RADIUS l0): the edge of the particles' volumes, half a spacing above the top row of a
flat lattice; closed loops and wall-to-wall corner arcs that enclose less than MIN_LOOP_AREA l0^2
(particle-noise holes) are dropped. "The block's top" below is that edge: top row + l0 / 2.
"""

from __future__ import annotations

import meshio
import numpy as np
import pytest

from workbench.rundir.snapshots import read_surface, surface_stem
from workbench.solvers.mps.output import (MIN_LOOP_AREA, colour_function, enclosed_area, free_surface_polylines,
                                          region_area, write_particles, write_snapshot)

L0 = 0.006
LENGTH, HEIGHT = 0.6, 0.3


def block(x0: float, x1: float, top: float, l0: float = L0) -> np.ndarray:
    """Fluid particles on the lattice (i l0, j l0) with x0 <= x <= x1, l0 <= y <= top."""
    xs = l0 * np.arange(int(round(x0 / l0)), int(round(x1 / l0)) + 1)
    ys = l0 * np.arange(1, int(round(top / l0)) + 1)
    x, y = np.meshgrid(xs, ys, indexing="ij")
    return np.column_stack([x.ravel(), y.ravel()])


def test_a_layer_at_rest_gives_one_polyline_at_its_top():
    """A layer from wall to wall (x = l0 .. L - l0, the MPS lattice): one polyline, from the left
    wall to the right wall, everywhere within l0 / 2 of the block's top (measured: 0.01 l0)."""
    top = 0.09
    lines = free_surface_polylines(block(L0, LENGTH - L0, top), LENGTH, HEIGHT, L0)
    assert len(lines) == 1
    line = lines[0]
    assert line[:, 0].min() == pytest.approx(0.0, abs=1e-9) and line[:, 0].max() == pytest.approx(LENGTH, abs=1e-9)
    assert np.abs(line[:, 1] - (top + 0.5 * L0)).max() < 0.5 * L0


def test_a_column_at_rest_gives_one_polyline_round_its_top_and_side():
    """A water column against the left wall (a dam break before the gate opens): one polyline that
    runs from the left wall along the top, down the free side to the floor; its top part within
    l0 / 2 of the block's top, its side within l0 / 2 of the block's side (last column + l0 / 2)."""
    top, right = 0.12, 0.06
    lines = free_surface_polylines(block(L0, right, top), LENGTH, HEIGHT, L0)
    assert len(lines) == 1
    line = lines[0]
    upper = line[line[:, 0] < right - 2 * L0]
    side = line[line[:, 1] < top - 2 * L0]
    assert np.abs(upper[:, 1] - (top + 0.5 * L0)).max() < 0.5 * L0
    assert np.abs(side[:, 0] - (right + 0.5 * L0)).max() < 0.5 * L0
    assert line[:, 1].min() == pytest.approx(0.0, abs=1e-9)  # it meets the floor


def test_particle_noise_leaves_no_holes_and_a_real_air_pocket_stays():
    """Particles displaced at random by up to 0.3 l0 (rougher than a rearranged lattice): still one
    polyline, within l0 of the block's top; a pocket of 5 x 5 missing particles (air entrapped in
    the water) is kept as a closed loop. (With the first version's level, 0.87 of a full lattice,
    this field gave 51 pieces.)"""
    rng = np.random.default_rng(7)
    top = 0.09
    particles = block(L0, LENGTH - L0, top)
    noisy = particles + rng.uniform(-0.3, 0.3, particles.shape) * L0
    lines = free_surface_polylines(noisy, LENGTH, HEIGHT, L0)
    assert len(lines) == 1
    assert np.abs(lines[0][:, 1] - (top + 0.5 * L0)).max() < L0
    centre = np.array([0.3, 0.045])
    pocket = np.all(np.abs(particles - centre) <= 2.01 * L0, axis=1)
    lines = free_surface_polylines(particles[~pocket], LENGTH, HEIGHT, L0)
    assert len(lines) == 2
    loop = min(lines, key=len)
    assert np.allclose(loop[0], loop[-1]) and enclosed_area(loop) > MIN_LOOP_AREA * L0**2
    assert np.hypot(*(loop.mean(axis=0) - centre)) < L0


def test_a_corner_left_by_a_fraction_of_a_spacing_gives_no_arc():
    """The fluid has moved 0.4 l0 away from the bottom-left corner (what a tank at rest does in the
    first second): no short arc across the corner, the free surface only."""
    particles = block(L0, LENGTH - L0, 0.09)
    corner = np.hypot(particles[:, 0], particles[:, 1]) < 3 * L0
    particles[corner] += 0.4 * L0 * particles[corner] / np.hypot(*particles[corner].T)[:, None]
    lines = free_surface_polylines(particles, LENGTH, HEIGHT, L0)
    assert len(lines) == 1 and lines[0][:, 1].min() > 0.09


def test_region_area_closes_an_arc_along_the_shorter_way_round_the_tank():
    arc = np.array([[0.0, 0.01], [0.005, 0.005], [0.01, 0.0]])  # cuts the bottom-left corner
    assert region_area(arc, LENGTH, HEIGHT, 1e-12) == pytest.approx(0.5 * 0.01 * 0.01, rel=1e-9)
    surface = np.array([[0.0, 0.1], [LENGTH, 0.1]])  # wall to wall: the smaller side is the water
    assert region_area(surface, LENGTH, HEIGHT, 1e-12) == pytest.approx(LENGTH * 0.1, rel=1e-9)
    inside = np.array([[0.1, 0.1], [0.2, 0.1]])  # ends inside the tank: never dropped
    assert region_area(inside, LENGTH, HEIGHT, 1e-12) == float("inf")


def test_colour_function_is_one_inside_zero_outside_and_a_half_at_the_particles_edge():
    x, y, colour, level = colour_function(block(L0, LENGTH - L0, 0.09), LENGTH, HEIGHT, L0)
    i = int(np.argmin(np.abs(x - 0.3)))
    assert colour[i, int(np.argmin(np.abs(y - 0.048)))] == pytest.approx(1.0, rel=1e-9)  # a lattice site
    assert colour[i, int(np.argmin(np.abs(y - 0.2)))] == 0.0
    assert level == 0.5
    edge = np.interp(0.09 + 0.5 * L0, y, colour[i])
    assert edge == pytest.approx(0.5, abs=0.02)


def test_no_fluid_no_surface():
    assert free_surface_polylines(np.zeros((0, 2)), LENGTH, HEIGHT, L0) == []


def test_particles_vtu_round_trips_every_field(tmp_path):
    rng = np.random.default_rng(1)
    n = 12
    pos, vel = rng.random((n, 2)), rng.normal(size=(n, 2))
    pressure = rng.random(n) * 1000
    kind = np.array([0] * 6 + [1] * 4 + [2] * 2, np.int8)
    surface = (np.arange(n) % 3 == 0).astype(np.int8)
    path = write_particles(tmp_path, 0.25, pos, vel, pressure, kind, surface)
    assert path.name == "field_t0.2500.vtu" and not list(tmp_path.glob(".*tmp*"))
    mesh = meshio.read(path)
    np.testing.assert_allclose(mesh.points[:, :2], pos)
    np.testing.assert_allclose(mesh.point_data["velocity"][:, :2], vel)
    np.testing.assert_allclose(mesh.point_data["pressure"], pressure)
    assert np.array_equal(mesh.point_data["type"], kind) and np.array_equal(mesh.point_data["surface"], surface)
    # the snapshot contract: fluid particles are water, wall and dummy particles the boundary
    assert np.array_equal(mesh.point_data["water_fraction"], (kind == 0).astype(float))
    assert np.array_equal(mesh.point_data["boundary"], (kind != 0).astype(np.int32))


def test_snapshot_writes_particles_and_the_surface_the_report_reads(tmp_path):
    particles = block(L0, LENGTH - L0, 0.09)
    n = len(particles)
    pos = np.vstack([particles, [[0.0, 0.0], [LENGTH, 0.0]]])  # two wall particles after the fluid
    kind = np.array([0] * n + [1, 1], np.int8)
    write_snapshot(tmp_path, 1.5, pos, np.zeros_like(pos), np.zeros(len(pos)), kind, np.zeros(len(pos), np.int8), n,
                   LENGTH, HEIGHT, L0)
    assert (tmp_path / "field_t1.5000.vtu").exists()
    t, lines = read_surface(tmp_path / f"{surface_stem(1.5)}.csv")
    assert t == pytest.approx(1.5) and len(lines) == 1
    assert np.abs(lines[0][:, 1] - (0.09 + 0.5 * L0)).max() < 0.5 * L0
