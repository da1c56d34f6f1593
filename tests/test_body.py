"""The whole-body label map generator: labels, kinds, sizes, holes, no overlap, determinism."""

import numpy as np
import pytest
from scipy import ndimage

from slicerecon.data.body import (
    BODY_SHAPE,
    BODY_SPACING,
    body_label_map,
    first_labels,
)
from slicerecon.errors import SliceReconError

SMALL = (60, 128, 128)


@pytest.fixture(scope="module")
def small():
    return body_label_map(shape=SMALL, n_labels=20, seed=3)


def _mask(labels, obj):
    """The object's label in its own box (and the box's slices)."""
    sl = tuple(slice(a, b) for a, b in obj.box)
    return labels[sl] == obj.label


def _slice_components(mask):
    """Per slice of a (Z, Y, X) mask: its 2D components' extents (rows, columns)."""
    out = []
    for s in mask:
        lab, _ = ndimage.label(s)
        out.append([(b[0].stop - b[0].start, b[1].stop - b[1].start)
                    for b in ndimage.find_objects(lab)])
    return out


def test_labels_kinds_and_order(small):
    labels, objs = small
    assert labels.shape == SMALL and labels.dtype == np.uint8
    assert np.array_equal(np.unique(labels), np.arange(21))
    assert [o.label for o in objs] == list(range(1, 21))
    kinds = [o.kind for o in objs]
    # 12 / 14 / 50 / 24 % of 20 by largest remainders
    assert {k: kinds.count(k) for k in set(kinds)} == {"organ": 2, "bone": 3, "vessel": 10,
                                                       "gland": 5}
    # interleaved: the first half holds half of each kind, to within one
    for k in ("organ", "bone", "vessel", "gland"):
        assert abs(kinds[:10].count(k) - kinds.count(k) / 2) <= 1
    assert objs[0].name == f"{objs[0].kind}_1"


def test_every_object_is_whole_and_in_its_box(small):
    """No overlap: each label's voxels are exactly the object as drawn (an object painted
    over another would leave the other short of its count), and its box is its tight
    bounding box, one voxel from the map's faces at least."""
    labels, objs = small
    counts = np.bincount(labels.ravel(), minlength=21)
    boxes = ndimage.find_objects(labels)
    for o in objs:
        assert counts[o.label] == o.voxels > 0
        assert tuple((s.start, s.stop) for s in boxes[o.label - 1]) == o.box
        for (a, b), n in zip(o.box, SMALL):
            assert 1 <= a < b <= n - 1


def test_sizes_of_each_kind(small):
    labels, objs = small
    by = {k: [o for o in objs if o.kind == k] for k in ("organ", "bone", "vessel", "gland")}
    assert min(o.voxels for o in by["organ"]) > max(o.voxels for o in by["gland"])
    for o in by["organ"]:
        dz, dy, dx = (b - a for a, b in o.box)
        assert dz >= 4 and dy >= 8 and dx >= 8
    for o in by["gland"]:  # a few slices
        assert 1 <= o.box[0][1] - o.box[0][0] <= 6
    for o in by["bone"]:  # long along z
        dz, dy, dx = (b - a for a, b in o.box)
        assert dz * BODY_SPACING[0] > 2 * max(dy, dx) * BODY_SPACING[1]
    for o in by["vessel"]:  # one to three voxels in radius: a single tube's section <= 7 px
        comps = _slice_components(_mask(labels, o))
        assert all(len(c) >= 1 for c in comps)  # present on every slice of its box
        if o.variant == "single":
            assert max(max(e) for c in comps for e in c) <= 7


def test_holes_and_branches(small):
    labels, objs = small
    variants = {(o.kind, o.variant) for o in objs}
    assert {("organ", "cavity"), ("organ", "tunnel"), ("bone", "hollow"),
            ("vessel", "branching"), ("vessel", "single")} <= variants
    for o in objs:
        m = _mask(labels, o)
        cavity = ndimage.binary_fill_holes(m).sum() - m.sum()
        slice_holes = max(ndimage.binary_fill_holes(s).sum() - s.sum() for s in m)
        branches = max(len(c) for c in _slice_components(m))
        if o.variant in ("cavity",) or (o.kind, o.variant) == ("bone", "hollow"):
            assert cavity > 0, o  # a closed cavity
        if o.variant == "tunnel":
            assert slice_holes > 0, o  # annular slices
        if o.variant == "branching":
            assert branches >= 2, o  # 1 -> 2
        if o.variant in ("solid", "single"):
            assert cavity == 0 and slice_holes == 0, o


def test_deterministic_from_the_seed(small):
    labels, objs = small
    again, objs2 = body_label_map(shape=SMALL, n_labels=20, seed=3)
    assert np.array_equal(labels, again) and objs == objs2
    other, _ = body_label_map(shape=SMALL, n_labels=20, seed=4)
    assert not np.array_equal(labels, other)


def test_first_labels_are_nested(small):
    labels, _ = small
    five = first_labels(labels, 5)
    assert np.array_equal(np.unique(five), np.arange(6))
    keep = labels <= 5
    assert np.array_equal(five[keep], labels[keep]) and not five[~keep].any()
    assert five.dtype == labels.dtype


def test_whole_body_size():
    """The benchmark's map: 100 labels in 300 x 512 x 512, every object whole."""
    labels, objs = body_label_map(n_labels=100, seed=0)
    assert labels.shape == BODY_SHAPE
    counts = np.bincount(labels.ravel(), minlength=101)
    assert [counts[o.label] for o in objs] == [o.voxels for o in objs]
    assert counts[1:].min() > 0
    kinds = [o.kind for o in objs]
    assert [kinds.count(k) for k in ("organ", "bone", "vessel", "gland")] == [12, 14, 50, 24]
    # organs are the large labels: each over 10^4 voxels, every gland under 10^4
    assert min(o.voxels for o in objs if o.kind == "organ") > 10_000
    assert max(o.voxels for o in objs if o.kind == "gland") < 10_000


@pytest.mark.parametrize("kw, word", [({"shape": (5, 64, 64)}, "shape"),
                                      ({"shape": (64, 64)}, "shape"),
                                      ({"spacing": (3.0, 0.0, 0.8)}, "spacing"),
                                      ({"n_labels": 0}, "n_labels"),
                                      ({"n_labels": 256}, "n_labels")])
def test_bad_arguments_name_the_parameter(kw, word):
    with pytest.raises(SliceReconError, match=word):
        body_label_map(**kw)


def test_a_map_too_small_for_its_objects_is_an_error():
    with pytest.raises(SliceReconError, match="cannot hold"):
        body_label_map(shape=(8, 16, 16), n_labels=40, seed=0)
