"""anny sources: meshes of the stated topology, shipped structures, attributes that act."""

import numpy as np
import pytest
import trimesh

from rank3dgan.data.meshops import boundary_loops, euler_characteristic
from rank3dgan.data.pairs import TRAIN


def _closed_genus0(verts, faces):
    m = trimesh.Trimesh(verts, faces, process=False)
    assert m.is_watertight and m.is_winding_consistent
    assert euler_characteristic(faces) == 2
    assert m.volume > 0


def test_lite_body_template(lite_template):
    t = lite_template
    assert t.verts.shape == (1155, 3) and len(t.faces) == 2306
    _closed_genus0(t.verts, t.faces)
    s = t.structure
    assert s.kind == "sphere" and len(s.triplets) == 24 and len(s.landmarks) == 30
    _check_structure(t)


def test_lite_body_pockets_are_filled_like_the_full_body(lite_template, body_template):
    from rank3dgan.data.anny_body import filled_body_submesh, lite_pocket_faces, lite_submesh
    from rank3dgan.geometry.mesh import validate_mesh

    assert lite_pocket_faces().sum() == 172
    sub = lite_submesh()
    assert sorted(len(loop) for loop in sub.fill_loops) == [6, 6, 12]  # eyes, mouth
    validate_mesh(lite_template.verts, lite_template.faces, "sphere")
    # the 3 fill vertices sit where the full body's fills are (mouth, eyes; lite is 1-4 cm off)
    full = filled_body_submesh()
    lite_fills = lite_template.verts[len(sub.source_ids) :]
    full_fills = body_template.verts[len(full.source_ids) :]
    dist = np.linalg.norm(lite_fills[:, None] - full_fills[None], axis=2).min(axis=1)
    assert (dist < 0.005).all()


def test_full_body_template(body_template):
    t = body_template
    assert t.verts.shape == (12411, 3) and len(t.faces) == 24818
    _closed_genus0(t.verts, t.faces)
    assert len(t.structure.triplets) == 26 and len(t.structure.landmarks) == 34
    _check_structure(t)
    counts = np.bincount(t.part_labels, minlength=8)
    assert dict(zip(t.part_names, counts, strict=True))["hand.L"] == 1602  # notes/anny.md §4


def _check_structure(t):
    s = t.structure
    lm = dict(zip(s.landmark_names, s.landmarks, strict=True))
    v = t.verts
    for name, vid in lm.items():  # L at +x, R mirrored, midline at x = 0
        if name.endswith(".L"):
            assert v[vid, 0] > 0.05
            np.testing.assert_allclose(v[lm[name[:-2] + ".R"]], v[vid] * [-1, 1, 1], atol=1e-5)
        elif not name.endswith(".R"):
            assert abs(v[vid, 0]) < 1e-4
    assert v[lm["head_top"], 2] > v[:, 2].max() - 0.002  # within 2 mm of the top
    assert v[lm["hand_tip.L"], 2] < v[lm["wrist.L"], 2] < v[lm["elbow.L"], 2]
    assert all(len(set(g)) == 3 for g in s.triplets)
    assert set(np.ravel(s.triplets)) == set(range(len(s.landmarks)))  # every landmark used
    # landmarks sit in their part
    parts = dict(zip(s.landmark_names, t.part_labels[list(s.landmarks)], strict=True))
    assert t.part_names[parts["head_top"]] == "head"
    assert t.part_names[parts["index_tip.L"]] == "hand.L"
    assert t.part_names[parts["knee.R"]] == "leg.R"
    assert set(np.unique(t.part_labels)) == set(range(8))


def test_structures_are_rigid(lite_template, body_template):
    structure = pytest.importorskip("rank3dgan.charts.structure")
    for t, expect in ((lite_template, 92), (body_template, 100)):
        s = t.structure
        cs = structure.ChartStructure(s.landmarks, s.triplets, s.landmark_names)
        rank, full = cs.rigidity_rank(t.verts)
        assert (rank, full) == (expect, expect)


def test_face_template(face_template):
    t = face_template
    assert t.verts.shape == (1789, 3)
    assert euler_characteristic(t.faces) == 1
    (loop,) = boundary_loops(t.faces)  # a disk
    m = trimesh.Trimesh(t.verts, t.faces, process=False)
    assert m.is_winding_consistent
    s = t.structure
    assert s.kind == "disk" and len(s.quadruplets) == 1
    corners = np.asarray(s.landmarks)[list(s.quadruplets[0])]
    pos = [int(np.flatnonzero(loop == c)[0]) for c in corners]
    shifted = [(p - pos[0]) % len(loop) for p in pos]
    assert shifted == sorted(shifted)  # in boundary order
    assert set(t.part_names) == {"skin", "nose", "mouth", "eyes"}
    assert (np.bincount(t.part_labels, minlength=4) > 100).all()


def test_face_quadruplet_matches_shipped_file(face_template):
    from rank3dgan.data import anny_face

    patch, nose = anny_face.face_patch()
    names, ids = anny_face.face_quadruplet(face_template.verts, face_template.faces, nose)
    s = face_template.structure
    assert tuple(names) == s.landmark_names and tuple(ids) == s.landmarks


def test_samples_reproduce_and_follow_the_appendix(lite_source):
    a = lite_source.sample(300, ("weight", "age"), np.random.default_rng(0))
    b = lite_source.sample(300, ("weight", "age"), np.random.default_rng(0))
    np.testing.assert_array_equal(a.params, b.params)
    w, age = a.attributes.T
    assert ((w <= 0.3) | (w >= 0.7)).all()
    assert ((age >= 0.75) & (age <= 0.9)).all()
    lo, hi = age < 0.795, age > 0.855  # age ends inside the adult range
    assert (lo | hi).all() and lo.any() and hi.any()
    np.testing.assert_array_equal(a.ends[:, 0] > 0, w >= 0.7)
    muscle = a.params[:, 2]
    assert muscle.max() <= 0.5  # weight ranked -> muscle kept low so weight shows


def test_attributes_change_geometry_in_their_direction(lite_source):
    from rank3dgan.data.anny_body import phenotype_matrix

    ramp = np.linspace(0, 1, 5)
    tall = lite_source.vertices(phenotype_matrix({"age": 0.8, "height": ramp}, 5))
    heights = np.ptp(tall[:, :, 2], axis=1)
    assert (np.diff(heights) > 0).all()
    faces = lite_source.template().faces
    heavy = lite_source.vertices(phenotype_matrix({"age": 0.8, "muscle": 0.0, "weight": ramp}, 5))
    vol = [trimesh.Trimesh(v, faces, process=False).volume for v in heavy]
    assert (np.diff(vol) > 0).all() and vol[-1] > 1.8 * vol[0]


def test_face_expressions_move_the_face(face_source, face_template):
    params = np.zeros((4, 9))
    params[:, :3] = [0.5, 0.8, 0.5]
    params[:, 3 + 3] = [0.0, 0.3, 0.7, 1.0]  # happy
    v = face_source.vertices(params)
    disp = np.linalg.norm(v - v[0], axis=2)
    assert (np.diff(disp.max(axis=1)) > 0).all() and disp.max() > 0.01
    np.testing.assert_allclose(v[0], face_template.verts, atol=1e-5)
    # surprise opens the jaw: the chin goes down
    params[:, 3 + 3] = 0
    params[1:, 3 + 5] = 1.0
    v = face_source.vertices(params)
    assert v[1, :, 2].min() < v[0, :, 2].min() - 0.005


def test_arms_raise_the_measured_angle():
    from scipy.stats import spearmanr

    from rank3dgan.data.anny_body import phenotype_matrix
    from rank3dgan.data.anny_sources import AnnyArmsSource

    src = AnnyArmsSource(lite=True, jitter_deg=0.0)
    raise_deg = np.linspace(0, 90, 7)
    params = np.concatenate([phenotype_matrix({"age": 0.8}, 7), np.c_[raise_deg, raise_deg]], 1)
    angle = src.measure(src.vertices(params), ("raised_arms",))[:, 0]
    assert (np.diff(angle) > 5).all()  # one body: strictly monotone in the raise
    assert angle[0] < 120 and angle[-1] > 220
    s = src.sample(40, ("raised_arms",), np.random.default_rng(1))
    angle = src.measure(src.vertices(s.params), ("raised_arms",))[:, 0]
    assert spearmanr(angle, s.params[:, -1]).statistic > 0.95  # random bodies


def test_prepared_lite_dataset(lite_dataset):
    ds = lite_dataset
    assert ds.verts.shape == (400, 1155, 3)
    assert ds.meta["provenance"]["anny"] == "0.6.2"
    p = ds.pairs
    cmp = p.labels >= 0
    truth = ds.attributes[p.i] > ds.attributes[p.j]
    np.testing.assert_array_equal((p.labels == 1)[cmp], (truth ^ p.flipped)[cmp])
    train = p.split == TRAIN
    assert p.flipped.sum() == round(0.1 * cmp[train].sum())
    np.testing.assert_allclose(ds.verts[0], _regen(ds, 0), atol=1e-6)


def _regen(ds, k):
    from rank3dgan.data.anny_sources import AnnyBodySource

    return AnnyBodySource(lite=True).vertices(ds.params[k : k + 1].astype(np.float64))[0]


@pytest.mark.parametrize("name", ["body", "face", "arms"])
def test_range_spread_fills_the_middle_and_keeps_the_ends_default(name):
    from rank3dgan.data.anny_sources import AnnyArmsSource, AnnyBodySource, AnnyFaceSource

    make, attrs = {
        "body": (lambda **o: AnnyBodySource(lite=True, **o), ("weight", "age")),
        "face": (AnnyFaceSource, ("gender", "fat")),
        "arms": (lambda **o: AnnyArmsSource(lite=True, **o), ("raised_arms", "weight")),
    }[name]
    ends = make().sample(2000, attrs, np.random.default_rng(0))
    again = make(spread="ends").sample(2000, attrs, np.random.default_rng(0))
    np.testing.assert_array_equal(ends.params, again.params)  # the default is the paper's
    spread = make(spread="range").sample(2000, attrs, np.random.default_rng(0))
    k = 1 if name == "arms" else 0  # a phenotype ranked over [0, 1]
    for s, middle in ((ends, 0), (spread, 2000 * 0.4 * 0.9)):
        w = s.params[:, s.param_names.index(attrs[k])]
        inside = ((w > 0.3) & (w < 0.7)).sum()
        assert inside == 0 if middle == 0 else inside > middle
    w = spread.params[:, spread.param_names.index(attrs[k])]
    np.testing.assert_array_equal(spread.ends[:, k], np.where(w >= 0.5, 1, -1))
    assert spread.info["spread"] == "range"
    if name == "arms":  # the raise too is spread over 0-90 degrees
        raise_deg = spread.params[:, -2:].mean(axis=1)
        assert ((raise_deg > 30) & (raise_deg < 60)).mean() > 0.3


def test_unknown_spread_is_a_clear_error():
    from rank3dgan.data import SourceError
    from rank3dgan.data.registry import get_source

    with pytest.raises(SourceError, match="unknown spread 'middle'; choose one of ends, range"):
        get_source("anny-face", spread="middle").sample(4, ("age",), np.random.default_rng(0))
    with pytest.raises(SourceError, match="bad options for source 'folder'"):
        get_source("folder", path="x", spread="range")
