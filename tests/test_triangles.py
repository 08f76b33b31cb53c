"""Embree triangle renders: depth and coverage against analytic answers."""

from __future__ import annotations

import manifold3d
import numpy as np
import pytest

from gv.errors import GvInputError
from gv.runtime.camera import Camera
from gv.runtime.triangles import TriangleMesh, TriangleScene


def quad(z: float, half: float = 1.0) -> TriangleMesh:
    v = np.array([[-half, -half, z], [half, -half, z], [half, half, z], [-half, half, z]])
    return TriangleMesh(v, np.array([[0, 1, 2], [0, 2, 3]]), color=(0.2, 0.6, 0.9))


def test_plane_facing_the_camera_has_exact_eye_depth() -> None:
    cam = Camera((0.0, 0.0, 5.0), (0.0, 0.0, 0.0), fov=40.0)
    img = TriangleScene([quad(-1.0, half=100.0)]).render(cam, 48, 32)
    np.testing.assert_allclose(img.eye_depth, 6.0, rtol=1e-6)
    _, dirs = cam.rays(48, 32)
    np.testing.assert_allclose(img.ray_distance, 6.0 / -dirs[..., 2], rtol=1e-6)
    assert np.all(img.rgba[..., 3] == 1.0)


def test_orthographic_coverage_of_a_square() -> None:
    cam = Camera((0.0, 0.0, 5.0), (0.0, 0.0, 0.0), ortho_height=4.0)
    img = TriangleScene([quad(0.0, half=1.0)]).render(cam, 64, 64)
    # the square spans half the image in each axis: exactly 32 × 32 pixel centres inside
    assert int((img.mesh_index == 0).sum()) == 32 * 32
    assert np.all(np.isinf(img.eye_depth[img.mesh_index < 0]))


def test_nearest_of_two_meshes_wins_and_model_matrix_applies() -> None:
    cam = Camera((0.0, 0.0, 10.0), (0.0, 0.0, 0.0), fov=30.0)
    box = TriangleMesh.from_manifold(manifold3d.Manifold.cube((1.0, 1.0, 1.0), center=True))
    m = np.eye(4)
    m[:3, :3] *= 2.0
    m[:3, 3] = (0.0, 0.0, 3.0)  # front face at z = 3 + 1 = 4
    scaled = TriangleMesh(box.vertices, box.faces, color=(1, 0, 0), model_matrix=m)
    img = TriangleScene([quad(0.0, half=5.0), scaled]).render(cam, 32, 32)
    assert img.mesh_index[16, 16] == 1
    assert img.eye_depth[16, 16] == pytest.approx(6.0, rel=1e-6)
    assert img.mesh_index[1, 1] == 0


def test_bad_meshes_are_refused() -> None:
    with pytest.raises(GvInputError):
        TriangleMesh(np.zeros((3, 2)), np.array([[0, 1, 2]]))
    with pytest.raises(GvInputError, match="index"):
        TriangleMesh(np.zeros((3, 3)), np.array([[0, 1, 5]]))
    with pytest.raises(GvInputError, match="invertible"):
        TriangleMesh(np.eye(3), np.array([[0, 1, 2]]), model_matrix=np.zeros((4, 4)))
    with pytest.raises(GvInputError, match="no such mesh file"):
        TriangleMesh.load("/nonexistent/mesh.obj")
