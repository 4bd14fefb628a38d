import numpy as np
import pytest

from rank3dgan.data.errors import DatasetWarning, SourceError
from rank3dgan.data.pairs import (
    HOLDOUT,
    TRAIN,
    add_label_noise,
    all_drawable_pairs,
    count_drawable_pairs,
    make_pairs,
    sample_pairs,
    sample_range_pairs,
    split_given_pairs,
    split_meshes,
)
from rank3dgan.data.sampling import sample_at_ends, sample_ends


def _data(n=600, a=2, seed=0):
    rng = np.random.default_rng(seed)
    ends = sample_ends(rng, n, a)
    return ends, sample_at_ends(rng, ends)


@pytest.mark.parametrize("n_attr", [1, 2, 3])
def test_labels_follow_ground_truth_and_ends(n_attr):
    ends, attrs = _data(a=n_attr)
    rng = np.random.default_rng(1)
    split = split_meshes(len(ends), 0.2, rng)
    pairs = make_pairs(ends, attrs, split, 500, 0.2, 0.0, rng)
    ai, aj = attrs[pairs.i], attrs[pairs.j]
    compared = pairs.labels >= 0
    assert compared.any(axis=1).all()  # every pair compares something
    # with 600 meshes every end pattern exists: every pair compares every attribute
    assert compared.all()
    np.testing.assert_array_equal(pairs.labels == 1, compared & (ai > aj))
    assert (ends[pairs.i] == -ends[pairs.j])[compared].all()  # opposite ends
    # order is random: labels are balanced
    assert 0.4 < (pairs.labels[compared] == 1).mean() < 0.6
    # distinct unordered pairs
    keys = {(min(a, b), max(a, b)) for a, b in zip(pairs.i, pairs.j, strict=True)}
    assert len(keys) == len(pairs)


def test_holdout_pairs_use_only_holdout_meshes():
    ends, attrs = _data()
    rng = np.random.default_rng(2)
    split = split_meshes(len(ends), 0.25, rng)
    assert split.sum() == 150
    pairs = make_pairs(ends, attrs, split, 400, 0.25, 0.0, rng)
    assert (pairs.split == HOLDOUT).sum() == 100
    for s in (TRAIN, HOLDOUT):
        sel = pairs.split == s
        assert (split[pairs.i[sel]] == s).all() and (split[pairs.j[sel]] == s).all()


def test_label_noise_flips_exact_fraction_of_training_labels_only():
    ends, attrs = _data()
    rng = np.random.default_rng(3)
    split = split_meshes(len(ends), 0.2, rng)
    clean = make_pairs(ends, attrs, split, 500, 0.2, 0.0, np.random.default_rng(4))
    noisy = make_pairs(ends, attrs, split, 500, 0.2, 0.15, np.random.default_rng(4))
    train = noisy.split == TRAIN
    n_compared = (clean.labels[train] >= 0).sum()
    assert noisy.flipped.sum() == round(0.15 * n_compared)
    assert not noisy.flipped[~train].any()
    np.testing.assert_array_equal(noisy.labels != clean.labels, noisy.flipped)
    np.testing.assert_array_equal(noisy.labels[noisy.flipped], 1 - clean.labels[noisy.flipped])


def test_noise_never_touches_uncompared_labels():
    labels = np.array([[1, -1], [0, -1], [-1, 1]], np.int8)
    noisy, flipped = add_label_noise(labels, np.ones(3, bool), 1.0, np.random.default_rng(0))
    np.testing.assert_array_equal(noisy, [[0, -1], [1, -1], [-1, 0]])
    assert flipped.sum() == 3


def test_pairs_reproduce_with_seed():
    ends, attrs = _data()
    split = split_meshes(len(ends), 0.1, np.random.default_rng(9))
    a = make_pairs(ends, attrs, split, 200, 0.1, 0.1, np.random.default_rng(7))
    b = make_pairs(ends, attrs, split, 200, 0.1, 0.1, np.random.default_rng(7))
    for k in ("i", "j", "labels", "split", "flipped"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k))


def test_refuses_subsets_missing_an_end():
    ends = np.ones((10, 1), np.int8)
    with pytest.raises(SourceError, match="both ends"):
        make_pairs(ends, np.ones((10, 1)), np.zeros(10, np.uint8), 5, 0.0, 0.0,
                   np.random.default_rng(0))  # fmt: skip
    with pytest.raises(SourceError, match="holdout"):
        split_meshes(10, 1.0, np.random.default_rng(0))


def test_given_pairs_drop_pairs_across_the_split():
    split = np.array([0, 0, 1, 1], np.uint8)
    i, j = np.array([0, 0, 2, 1]), np.array([1, 2, 3, 3])
    labels = np.array([[1], [0], [1], [1]], np.int8)
    pairs, dropped = split_given_pairs(i, j, labels, split, 0.0, np.random.default_rng(0))
    assert dropped == 2
    np.testing.assert_array_equal(pairs.i, [0, 2])
    np.testing.assert_array_equal(pairs.split, [0, 1])


def _reachable_pairs(ends):
    """Slow reference of what `sample_pairs` can draw: for every mesh i, the partners at the
    opposite end of every attribute, or (when there are none) of some single attribute."""
    pairs = set()
    for i in range(len(ends)):
        full = [j for j in range(len(ends)) if (ends[j] == -ends[i]).all()]
        one = [j for j in range(len(ends)) if (ends[j] == -ends[i]).any()]
        pairs |= {(min(i, j), max(i, j)) for j in (full or one)}
    return pairs


@pytest.mark.parametrize("n, n_attr, seed", [(7, 1, 0), (9, 2, 1), (12, 3, 2), (6, 2, 3)])
def test_drawable_pairs_match_a_slow_reference(n, n_attr, seed):
    rng = np.random.default_rng(seed)
    ends = rng.choice(np.array([-1, 1], np.int8), size=(n, n_attr))
    ends[: n // 3] = ends[0]  # uneven patterns, some absent
    attrs = rng.normal(size=(n, n_attr))
    expected = _reachable_pairs(ends)
    assert count_drawable_pairs(ends) == len(expected)
    i, j, labels = all_drawable_pairs(ends, attrs, np.arange(n), np.random.default_rng(0))
    assert {(min(a, b), max(a, b)) for a, b in zip(i, j)} == expected and len(i) == len(expected)
    np.testing.assert_array_equal(labels >= 0, ends[i] == -ends[j])
    # the sampler, asked for more than there are, never draws a pair outside them
    si, sj, _ = sample_pairs(ends, attrs, np.arange(n), 4 * len(expected), rng)
    assert {(min(a, b), max(a, b)) for a, b in zip(si, sj)} <= expected


def test_a_small_holdout_gets_every_pair_it_allows_and_one_warning():
    ends = np.array([[1], [-1]] * 8 + [[1], [1], [1], [-1]], np.int8)  # last 4 held out
    attrs = np.arange(20, dtype=float)[:, None] * ends
    split = np.array([TRAIN] * 16 + [HOLDOUT] * 4, np.uint8)
    with pytest.warns(DatasetWarning, match=r"held-out meshes \(4\) allow 3 of the 5") as caught:
        pairs = make_pairs(ends, attrs, split, 20, 0.25, 0.0, np.random.default_rng(0))
    assert len(caught) == 1
    held = pairs.split == HOLDOUT
    got = {(min(a, b), max(a, b)) for a, b in zip(pairs.i[held], pairs.j[held])}
    assert got == {(16, 19), (17, 19), (18, 19)}  # all of them, once each
    assert (pairs.split == TRAIN).sum() == 15 and (pairs.labels >= 0).all()


def test_a_holdout_at_one_end_gets_no_pairs_and_the_rest_is_unchanged():
    ends = np.array([[1], [-1]] * 9 + [[1], [1]], np.int8)
    attrs = np.arange(20, dtype=float)[:, None] * ends
    split = np.array([TRAIN] * 18 + [HOLDOUT] * 2, np.uint8)
    with pytest.warns(DatasetWarning, match="allow 0 of the 1"):
        pairs = make_pairs(ends, attrs, split, 10, 0.1, 0.0, np.random.default_rng(0))
    assert (pairs.split == HOLDOUT).sum() == 0 and len(pairs) == 9
    # the training pairs are the ones drawn when the held-out split asks for nothing
    train_only = make_pairs(ends, attrs, split, 9, 0.0, 0.0, np.random.default_rng(0))
    np.testing.assert_array_equal(pairs.i, train_only.i)
    np.testing.assert_array_equal(pairs.j, train_only.j)


def test_a_holdout_missing_one_attributes_end_compares_the_others():
    rng = np.random.default_rng(5)
    ends = sample_ends(rng, 200, 2)
    ends[150:, 1] = 1  # the held-out meshes are all at the top of attribute 1
    attrs = sample_at_ends(rng, ends)
    split = np.array([TRAIN] * 150 + [HOLDOUT] * 50, np.uint8)
    pairs = make_pairs(ends, attrs, split, 100, 0.2, 0.0, np.random.default_rng(1))
    held = pairs.split == HOLDOUT
    assert held.sum() == 20
    assert (pairs.labels[held, 0] >= 0).all() and (pairs.labels[held, 1] == -1).all()


def test_nothing_to_draw_names_the_flag():
    ends = np.array([[1], [-1], [1], [1]], np.int8)
    attrs = np.arange(4, dtype=float)[:, None]
    with pytest.raises(SourceError, match=r"training meshes \(1\).*--meshes"):
        make_pairs(ends, attrs, np.array([0, 1, 1, 1], np.uint8), 4, 0.5, 0.0,
                   np.random.default_rng(0))  # fmt: skip
    with pytest.raises(SourceError, match=r"any of the 1 pairs.*--meshes.*--pairs"):
        make_pairs(ends, attrs, np.array([1, 0, 1, 1], np.uint8), 1, 0.9, 0.0,
                   np.random.default_rng(0))  # fmt: skip


def slow_quantiles(values):
    """(M, A) -> (M, A) each value's rank among its column, over M - 1, by counting."""
    m = len(values)
    out = np.zeros(values.shape)
    for a in range(values.shape[1]):
        for k in range(m):
            below = sum(values[t, a] < values[k, a] for t in range(m))
            ties = sum(values[t, a] == values[k, a] and t < k for t in range(m))
            out[k, a] = (below + ties) / (m - 1)
    return out


@pytest.mark.parametrize("n_attr", [1, 2])
def test_range_pairs_keep_the_gap_and_label_every_attribute_that_far_apart(n_attr):
    rng = np.random.default_rng(3)
    attrs = rng.normal(size=(120, n_attr))
    candidates = np.sort(rng.choice(120, 90, replace=False))
    i, j, labels = sample_range_pairs(attrs, candidates, 300, 0.25, np.random.default_rng(4))
    q = dict(zip(candidates, slow_quantiles(attrs[candidates]), strict=True))
    assert len({(min(a, b), max(a, b)) for a, b in zip(i, j, strict=True)}) == 300
    for p in range(300):
        assert i[p] in q and j[p] in q and i[p] != j[p]
        far = np.abs(q[i[p]] - q[j[p]]) >= 0.25 - 1e-12
        assert far.any()
        expected = np.where(far, (attrs[i[p]] > attrs[j[p]]).astype(int), -1)
        np.testing.assert_array_equal(labels[p], expected)
    # Unlike end pairs, the members come from the whole range: the middle half holds a share.
    members = np.concatenate([[q[k][0] for k in i], [q[k][0] for k in j]])
    assert 0.2 < np.mean((members > 0.25) & (members < 0.75)) < 0.5
    assert 0.4 < np.mean(labels[labels >= 0]) < 0.6  # the order is random


def test_range_pairs_in_make_pairs_stay_in_their_split_and_refuse_bad_gaps():
    rng = np.random.default_rng(0)
    attrs = rng.uniform(size=(200, 1))
    ends = np.where(attrs > 0.5, 1, -1).astype(np.int8)
    split = split_meshes(200, 0.2, rng)
    pairs = make_pairs(ends, attrs, split, 100, 0.2, 0.1, rng, min_gap=0.3)
    assert (pairs.split == TRAIN).sum() == 80 and (pairs.split == HOLDOUT).sum() == 20
    np.testing.assert_array_equal(split[pairs.i], pairs.split)
    np.testing.assert_array_equal(split[pairs.j], pairs.split)
    assert pairs.flipped.sum() == 8 and not pairs.flipped[pairs.split == HOLDOUT].any()
    for gap in (0.0, 0.6):
        with pytest.raises(SourceError, match="quantile gap"):
            sample_range_pairs(attrs, np.arange(200), 5, gap, rng)
    with pytest.raises(SourceError, match="known value"):
        sample_range_pairs(np.array([[0.0], [np.nan]]), np.arange(2), 1, 0.5, rng)
