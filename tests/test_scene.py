"""Obstacle meshes: loading with clear errors, dense deterministic surface samples."""

import numpy as np
import pytest
import trimesh

from sculptcam.errors import InputError
from sculptcam.geometry.scene import (
    load_obstacle,
    obstacle_points,
    obstacle_spacing,
    sample_margin,
    sample_mesh,
)


def test_load_obstacle_reads_a_mesh(tmp_path):
    path = tmp_path / "box.stl"
    trimesh.creation.box((10, 20, 30)).export(path)
    mesh = load_obstacle(path)
    assert len(mesh.faces) == 12
    np.testing.assert_allclose(mesh.bounds, [[-5, -10, -15], [5, 10, 15]])


@pytest.mark.parametrize(
    "name, content, problem",
    [
        ("missing.stl", None, "not found"),
        ("junk.stl", b"solid x\nthis is not an stl\n", "no triangles"),
        (
            "bad.ply",
            b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nend_header\n1 2\n",
            "cannot read",
        ),  # fmt: skip
        ("empty.obj", b"# nothing here\n", "no triangles"),
    ],
)
def test_load_obstacle_errors_name_the_file(tmp_path, name, content, problem):
    path = tmp_path / name
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(InputError) as err:
        load_obstacle(path)
    assert name in str(err.value)
    assert problem in str(err.value)
    assert err.value.exit_code == 2


def test_sample_mesh_covers_the_surface_within_the_margin():
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=12.0)
    spacing = 0.8
    pts = sample_mesh(mesh, spacing)
    # Deterministic and unique.
    np.testing.assert_array_equal(pts, sample_mesh(mesh, spacing))
    assert len(np.unique(pts, axis=0)) == len(pts)
    # Every point of every face is within spacing/√3 of a sample.
    rng = np.random.default_rng(7)
    probe, _ = trimesh.sample.sample_surface(mesh, 20000, seed=rng.integers(1 << 31))
    from scipy.spatial import cKDTree

    dist, _ = cKDTree(pts).query(probe)
    assert dist.max() <= sample_margin(spacing) + 1e-9
    # Samples lie on the mesh faces (here: within the sphere's chord sag of radius 12).
    r = np.linalg.norm(pts, axis=1)
    assert r.max() <= 12.0 + 1e-9 and r.min() > 11.0


def test_obstacle_spacing_follows_the_lambda_step():
    assert obstacle_spacing(6.0, 35.0, 1.0) == pytest.approx(35 * np.pi / 180)
    assert obstacle_spacing(6.0, 35.0, 10.0) == pytest.approx(1.5)  # ≤ R/4
    assert obstacle_spacing(6.0, 5.0, 0.1) == pytest.approx(0.25)  # ≥ 0.25 mm


def test_obstacle_points_stacks_meshes(tmp_path):
    a, b = tmp_path / "a.stl", tmp_path / "b.stl"
    trimesh.creation.box((4, 4, 4)).export(a)
    trimesh.creation.box((2, 2, 2)).export(b)
    pts = obstacle_points([a, b], 1.0)
    assert len(pts) == len(sample_mesh(load_obstacle(a), 1.0)) + len(
        sample_mesh(load_obstacle(b), 1.0)
    )
    assert obstacle_points([], 1.0).shape == (0, 3)
