"""Tests of the headless mesh renderer (rank3dgan.render)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from PIL import Image

from rank3dgan import render
from rank3dgan.render import (
    RenderStyle,
    rasterize_triangles,
    render_grid,
    render_views,
    save_png,
)

PLAIN = RenderStyle(antialias=1, margin=0.0)


def _cube(side: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    box = trimesh.creation.box(extents=(side, side, side))
    return np.asarray(box.vertices), np.asarray(box.faces)


def _ink(image: np.ndarray) -> np.ndarray:
    """(H, W) mask of pixels that are not the white background."""
    return (image != 255).any(axis=-1)


def _extent(mask: np.ndarray) -> tuple[int, int]:
    rows, cols = np.nonzero(mask)
    return rows.max() - rows.min() + 1, cols.max() - cols.min() + 1


def _reference_rasterize(points, faces, height, width):
    """Pixel by pixel, triangle by triangle: the obviously correct z-buffer."""
    face_index = np.full((height, width), -1)
    depth = np.full((height, width), np.inf)
    for row in range(height):
        for col in range(width):
            p = np.array([col + 0.5, row + 0.5])
            for f, (a, b, c) in enumerate(points[faces]):
                m = np.array([b[:2] - a[:2], c[:2] - a[:2]]).T
                b1, b2 = np.linalg.solve(m, p - a[:2])
                if b1 >= 0 and b2 >= 0 and b1 + b2 <= 1:
                    z = a[2] + b1 * (b[2] - a[2]) + b2 * (c[2] - a[2])
                    if z < depth[row, col]:
                        depth[row, col], face_index[row, col] = z, f
    return face_index, depth


def test_rasterizer_matches_pixel_by_pixel_reference():
    rng = np.random.default_rng(0)
    points = np.concatenate([rng.uniform(-4, 24, (30, 2)), rng.uniform(0, 1, (30, 1))], axis=1)
    faces = rng.integers(0, 30, (10, 3))
    faces = faces[
        (faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])
    ]
    expected_index, expected_depth = _reference_rasterize(points, faces, 20, 20)
    for max_fragments in (1 << 22, 7):  # one chunk, and many small chunks
        face_index, bary, depth = rasterize_triangles(points, faces, 20, 20, max_fragments)
        np.testing.assert_array_equal(face_index, expected_index)
        np.testing.assert_allclose(depth, expected_depth)
        covered = face_index >= 0
        np.testing.assert_allclose(bary[covered].sum(axis=1), 1.0)
        assert (bary[covered] >= -1e-9).all()


@pytest.mark.parametrize("near_first", [True, False])
def test_near_triangle_occludes_far_one_in_either_draw_order(near_first):
    big = [[0, 0, 5.0], [32, 0, 5.0], [0, 32, 5.0]]  # far, covers the top-left half
    small = [[2, 2, 1.0], [20, 2, 1.0], [2, 20, 1.0]]  # near, inside it
    points = np.array(small + big if near_first else big + small)
    faces = np.array([[0, 1, 2], [3, 4, 5]])
    near = 0 if near_first else 1
    face_index, _, depth = rasterize_triangles(points, faces, 32, 32)
    row, col = np.mgrid[0:32, 0:32] + 0.5  # pixel centres
    inside_small = (col >= 2) & (row >= 2) & (col + row <= 22)
    assert inside_small.sum() > 50
    assert (face_index[inside_small] == near).all()
    assert (depth[inside_small] == 1.0).all()
    assert (face_index[~inside_small & (face_index >= 0)] == 1 - near).all()


def test_unit_cube_front_is_a_filled_square_of_the_expected_extent():
    verts, faces = _cube(1.0)
    # The camera frames [-1, 1]^3 with no margin: 32 pixels per unit on a 64-pixel view.
    bounds = np.array([[-1.0, -1, -1], [1, 1, 1]])
    image = render_views(verts, faces, views=("front",), size=64, bounds=bounds, style=PLAIN)
    assert image.shape == (64, 64, 3) and image.dtype == np.uint8
    expected = np.zeros((64, 64), dtype=bool)
    expected[16:48, 16:48] = True
    np.testing.assert_array_equal(_ink(image), expected)
    assert (image[~expected] == 255).all()  # background is white


def test_views_sit_side_by_side_and_follow_up_and_front_axes():
    tall = trimesh.creation.box(extents=(0.2, 0.2, 1.0))
    nose = trimesh.creation.box(extents=(0.1, 0.3, 0.1))
    nose.apply_translation((0, -0.2, 0.3))  # sticks out of the front (-Y) of the body
    body = trimesh.util.concatenate([tall, nose])
    image = render_views(body.vertices, body.faces, size=64, style=PLAIN)
    assert image.shape == (64, 128, 3)
    front, side = _ink(image[:, :64]), _ink(image[:, 64:])
    rows, cols = _extent(front)
    assert rows > 2 * cols  # Z is drawn upwards
    leftmost = np.array([np.flatnonzero(r).min() if r.any() else 64 for r in side])
    nose_row, foot_row = int(np.argmin(leftmost)), int(np.nonzero(side)[0].max())
    assert nose_row < 32 < foot_row  # the nose is in the upper half
    assert leftmost[nose_row] < leftmost[foot_row] - 5  # in profile it points to the image left
    # The same box with Y up, facing +Z: the front view now sees a square, the side a wide box.
    flat = trimesh.creation.box(extents=(0.2, 0.2, 1.0))
    image = render_views(flat.vertices, flat.faces, size=64, up_axis="y", style=PLAIN)
    front_rows, front_cols = _extent(_ink(image[:, :64]))
    side_rows, side_cols = _extent(_ink(image[:, 64:]))
    assert front_rows == front_cols and side_cols > 2 * side_rows


def _triangle_facing(normal_tilt_deg: float, flip: bool = False):
    """A triangle in the front view (looking along +Y) whose normal is tilted about the X axis."""
    t = np.deg2rad(normal_tilt_deg)
    # In-plane axes: X and the up direction tilted towards the camera.
    up = np.array([0.0, -np.sin(t), np.cos(t)])
    verts = np.array([[-1, 0, 0], [1, 0, 0], [0, 0, 0]]) + np.outer([0, 0, 1.8], up)
    verts = verts - np.outer([1, 1, 1], up) * 0.9
    faces = np.array([[0, 2, 1]]) if not flip else np.array([[0, 1, 2]])
    return verts, faces


def test_lambert_face_towards_the_light_is_brighter_by_the_cosine():
    style = RenderStyle(antialias=1, light=(0, 0, 1), ambient=0.2, smooth=False)
    bounds = np.array([[-1.0, -1, -1], [1, 1, 1]])
    values = {}
    for tilt in (0.0, 60.0):
        verts, faces = _triangle_facing(tilt)
        image = render_views(verts, faces, ("front",), size=48, bounds=bounds, style=style)
        values[tilt] = image[_ink(image)]
        assert (values[tilt] == values[tilt][0]).all()  # flat shading: one colour
    color = np.array(style.color)
    np.testing.assert_allclose(values[0.0][0], np.round(255 * color * 1.0), atol=1)
    np.testing.assert_allclose(values[60.0][0], np.round(255 * color * (0.2 + 0.8 * 0.5)), atol=1)
    assert (values[0.0][0] > values[60.0][0]).all()


def test_two_sided_lighting_ignores_winding():
    style = RenderStyle(antialias=1, light=(0, 0, 1), smooth=True)
    verts, faces = _triangle_facing(30.0)
    _, flipped = _triangle_facing(30.0, flip=True)
    a = render_views(verts, faces, ("front",), size=32, style=style)
    b = render_views(verts, flipped, ("front",), size=32, style=style)
    np.testing.assert_array_equal(a, b)
    assert _ink(a).sum() > 100


def test_grid_uses_one_camera_so_sizes_differ():
    small, faces = _cube(1.0)
    large = small * 2.0
    grid = render_grid([small, large], faces, views=("front",), size=64, style=PLAIN)
    assert grid.shape == (64, 64 * 2 + 1, 3)
    assert (grid[:, 64] == 200).all()  # separator between the cells
    small_extent = _extent(_ink(grid[:, :64]))
    large_extent = _extent(_ink(grid[:, 65:]))
    assert large_extent == (64, 64)  # the larger cube fills the frame (no margin)
    assert small_extent == (32, 32)
    # Rendered alone, each mesh is framed by itself and both fill the view.
    alone = [
        _extent(_ink(render_views(v, faces, ("front",), 64, style=PLAIN))) for v in (small, large)
    ]
    assert alone[0] == alone[1]


def test_grid_layout_labels_and_array_input():
    verts, faces = _cube(1.0)
    stack = np.stack([verts * s for s in (0.5, 0.75, 1.0)])  # (M, V, 3)
    labels = [f"weight={w:+.2f}" for w in (-1, 0, 1)]
    grid = render_grid(stack, faces, rows=2, labels=labels, size=32)
    strip = grid.shape[0] // 2 - 32
    assert strip > 0
    assert grid.shape == (2 * (strip + 32) + 1, 2 * 64 + 1, 3)
    assert _ink(grid[:strip, :64]).any()  # the label is drawn above the first cell
    assert not _ink(grid[strip + 32 + 1 :, 65:]).any()  # the fourth cell is empty


def test_accepts_torch_tensors():
    torch = pytest.importorskip("torch")
    verts, faces = _cube(1.0)
    a = render_views(torch.as_tensor(verts), torch.as_tensor(faces), size=32)
    np.testing.assert_array_equal(a, render_views(verts, faces, size=32))


def test_renders_a_12k_vertex_mesh():
    mesh = trimesh.creation.icosphere(subdivisions=5)  # 10242 vertices, 20480 faces
    image = render_views(mesh.vertices, mesh.faces, size=256)
    assert image.shape == (256, 512, 3)
    rows, cols = _extent(_ink(image[:, :256]))
    assert abs(rows - 256 * 0.88) <= 2 and abs(cols - 256 * 0.88) <= 2


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda v, f: render_views(v[:, :2], f), r"\(V, 3\)"),
        (lambda v, f: render_views(v, f[:, :2]), r"\(F, 3\)"),
        (lambda v, f: render_views(v, f + 100), "verts has 8 rows"),
        (lambda v, f: render_views(v, f.astype(float)), "integer"),
        (lambda v, f: render_views(v * np.nan, f), "NaN"),
        (lambda v, f: render_views(v, f, bounds=np.zeros(3)), r"\(2, 3\)"),
        (lambda v, f: render_views(v, f, views=("top",)), "view must be one of"),
        (lambda v, f: render_views(v, f, up_axis="w"), "axis must be one of"),
        (lambda v, f: render_views(v, f, front_axis="z"), "perpendicular"),
        (lambda v, f: render_grid(v[None], f, rows=1, cols=1, labels=["a", "b"]), "one string"),
        (lambda v, f: render_grid([v, v, v], f, rows=1, cols=2), "cannot hold 3"),
        (lambda v, f: render_grid(v, f), r"\(M, V, 3\)"),
    ],
)
def test_bad_inputs_raise_clear_errors(call, message):
    verts, faces = _cube(1.0)
    with pytest.raises(ValueError, match=message):
        call(verts, faces)


def test_save_png_is_readable_and_atomic(tmp_path, monkeypatch):
    verts, faces = _cube(1.0)
    image = render_views(verts, faces, size=32)
    path = save_png(image, tmp_path / "grid.png")
    np.testing.assert_array_equal(np.asarray(Image.open(path)), image)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["grid.png"]  # no temp file left

    def broken_save(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(Image.Image, "save", broken_save)
    with pytest.raises(OSError, match="disk full"):
        save_png(image, tmp_path / "other.png")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["grid.png"]  # nothing partial


def test_save_png_refuses_bad_images_and_missing_folders(tmp_path):
    with pytest.raises(ValueError, match=r"\(H, W, 3\)"):
        save_png(np.zeros((4, 4, 3)), tmp_path / "a.png")  # float, not uint8
    with pytest.raises(FileNotFoundError, match="does not exist"):
        save_png(np.zeros((4, 4, 3), np.uint8), tmp_path / "missing" / "a.png")
    assert list(tmp_path.iterdir()) == []


def test_views_constant_lists_every_view():
    for view in render.VIEWS:
        assert render.view_basis(view).shape == (3, 3)


def test_face_colors_replace_the_style_colour():
    verts, faces = _cube(1.0)
    colors = np.zeros((len(faces), 3))
    colors[:, 0] = 1.0  # every face pure red
    image = render_views(verts, faces, size=32, style=PLAIN, face_colors=colors)
    ink = image[_ink(image)]
    assert (ink[:, 1:] == 0).all() and (ink[:, 0] > 0).all()
    with pytest.raises(ValueError, match=r"face_colors must have shape \(F, 3\) = \(12, 3\)"):
        render_views(verts, faces, face_colors=colors[:5])


def test_projected_points_land_where_the_mesh_is_drawn():
    verts, faces = _cube(1.0)
    image = render_views(verts, faces, ("front", "side"), size=40, style=PLAIN)
    pixels = render.project_points(verts, render.mesh_bounds([verts]), ("front", "side"), 40,
                                   style=PLAIN)  # fmt: skip
    assert pixels.shape == (8, 2, 2)
    for k in range(2):  # the corners span the drawn square of each view
        rows, cols = np.nonzero(_ink(image[:, 40 * k : 40 * (k + 1)]))
        assert pixels[:, k, 0].min() == pytest.approx(40 * k + cols.min(), abs=1)
        assert pixels[:, k, 0].max() == pytest.approx(40 * k + cols.max() + 1, abs=1)
        assert pixels[:, k, 1].min() == pytest.approx(rows.min(), abs=1)
        assert pixels[:, k, 1].max() == pytest.approx(rows.max() + 1, abs=1)


def test_marked_vertex_is_drawn_and_named_only_where_seen():
    mesh = trimesh.creation.icosphere(subdivisions=3)
    verts = np.asarray(mesh.vertices)
    front = int(np.argmin(verts[:, 1]))  # faces -y: seen from the front, hidden from the back
    image = render.render_marked(verts, mesh.faces, [front], ["tip"], ("front", "back"), 128)
    assert image.shape == (128, 256, 3)
    red = (image[..., 0].astype(int) - image[..., 1] > 80) & (image[..., 0] > 150)
    assert red[:, :128].sum() > 10 and red[:, 128:].sum() == 0
    unnamed = render.render_marked(verts, mesh.faces, [front], [""], ("front", "back"), 128)
    label = (image != unnamed).any(axis=-1)  # the text's pixels
    assert label[:, :128].sum() > 5 and label[:, 128:].sum() == 0
    with pytest.raises(ValueError, match="labels must name every marked vertex"):
        render.render_marked(verts, mesh.faces, [front], [], ("front",), 32)
