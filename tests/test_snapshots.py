"""The snapshot contract (workbench/rundir/snapshots.py): a field snapshot written by any program
(here by the test itself, with meshio) is read back, and one that breaks the contract is named."""

from __future__ import annotations

import meshio
import numpy as np
import pytest

from workbench.report.figures import read_field_snapshot
from workbench.rundir.snapshots import FieldProblem, field_path, read_field, write_cell_field, write_particle_field


def test_particles_round_trip_through_the_contract(tmp_path):
    rng = np.random.default_rng(3)
    pos, vel, p = rng.random((9, 2)), rng.normal(size=(9, 2)), 1000 * rng.random(9)
    boundary = np.arange(9) >= 6
    path = write_particle_field(tmp_path, 0.5, pos, p, vel, (~boundary).astype(float), boundary=boundary)
    assert path == field_path(tmp_path, 0.5) and path.name == "field_t0.5000.vtu"
    fld = read_field(path)
    assert fld.kind == "particles"
    np.testing.assert_allclose(fld.points, pos)
    np.testing.assert_allclose(fld.velocity, vel)
    np.testing.assert_allclose(fld.pressure, p)
    assert np.array_equal(fld.boundary, boundary) and np.array_equal(fld.water_fraction, (~boundary).astype(float))


def test_a_hexahedral_grid_written_by_another_program_is_read_as_its_cells(tmp_path):
    """An extruded 2-D mesh (one hexahedron deep, nodes in VTK order) as OpenFOAM's tools write it:
    the report reads its four lowest nodes as the cell, and the fractional water as given."""
    nx, ny, h = 3, 2, 0.1
    xs, ys, zs = np.meshgrid(np.arange(nx + 1) * h, np.arange(ny + 1) * h, [0.0, 0.01], indexing="ij")
    pts = np.column_stack([xs.ravel(), ys.ravel(), zs.ravel()])

    def node(i, j, k):
        return (i * (ny + 1) + j) * 2 + k

    hexes = np.array([[node(i, j, 0), node(i + 1, j, 0), node(i + 1, j + 1, 0), node(i, j + 1, 0),
                       node(i, j, 1), node(i + 1, j, 1), node(i + 1, j + 1, 1), node(i, j + 1, 1)]
                      for i in range(nx) for j in range(ny)])
    water = np.array([1.0, 0.4] * nx)
    folder = tmp_path / "snapshots"
    folder.mkdir()
    meshio.write(folder / "field_t1.0000.vtu", meshio.Mesh(pts, [("hexahedron", hexes)], cell_data={
        "pressure": [np.arange(len(hexes), dtype=float)], "velocity": [np.zeros((len(hexes), 3))],
        "water_fraction": [water], "something_else": [np.ones(len(hexes))]}))
    snap = read_field_snapshot("outside", tmp_path, 1.0)
    assert snap.kind == "cells" and snap.polygons.shape == (6, 4, 2)
    assert np.allclose(snap.polygons.min(axis=1), [[i * h, j * h] for i in range(nx) for j in range(ny)])
    assert np.array_equal(snap.water, water >= 0.5)
    assert read_field_snapshot("outside", tmp_path, 2.0) is None  # no snapshot at that time


def test_cells_written_with_the_contract_keep_their_extra_arrays(tmp_path):
    pts = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    path = write_cell_field(tmp_path, 0.0, pts, [[0, 1, 2, 3]], [5.0], [[1.0, 2.0]], [0.25], extra={"phi": [0.1]})
    fld = read_field(path)
    assert fld.kind == "cells" and fld.pressure.tolist() == [5.0] and fld.velocity.tolist() == [[1.0, 2.0]]
    assert meshio.read(path).cell_data["phi"][0].tolist() == [0.1]


@pytest.mark.parametrize("drop", ["pressure", "velocity", "water_fraction"])
def test_a_field_without_a_contract_array_is_named(tmp_path, drop):
    data = {"pressure": np.zeros(3), "velocity": np.zeros((3, 3)), "water_fraction": np.ones(3)}
    del data[drop]
    meshio.write(tmp_path / "field_t0.0000.vtu", meshio.Mesh(np.zeros((3, 3)), [("vertex", np.arange(3)[:, None])],
                                                             point_data=data))
    with pytest.raises(FieldProblem, match=f"field_t0.0000.vtu: particles without point data {drop}"):
        read_field(tmp_path / "field_t0.0000.vtu")
