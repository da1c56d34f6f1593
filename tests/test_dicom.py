"""DICOM input: RTSTRUCT contours, DICOM SEG label maps, and contours from given loops.

The synthetic DICOM files are built here with pydicom (``make_rtstruct``, ``make_seg``); the
real ones are STS_001's RTSTRUCT with its mask and the dcmqi liver SEG with its NRRD.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from slicerecon.contours.slices import _nesting, contours_from_loops, slice_contours
from slicerecon.contours.curves import curve_length, point_in_polygon, signed_area
from slicerecon.contours.slices import roi_contours
from slicerecon.io.dicom import DicomWarning, dicom_modality, is_dicom_file
from slicerecon.io.rtstruct import default_sample_spacing, read_rtstruct, select_roi
from slicerecon.io.seg import read_dicom_seg, read_dicom_volume
from slicerecon.errors import (
    CurveError,
    InputFileError,
    LabelError,
    SliceReconError,
    SpacingError,
    VolumeError,
)
from slicerecon.io.volume import SpacingWarning, read_volume

REAL = Path(__file__).resolve().parents[1].parent / "shared" / "data_real"
STS = REAL / "ibsi_sts001"
LIVER = REAL / "dicomseg_liver"

RTSTRUCT_UID = "1.2.840.10008.5.1.4.1.1.481.3"
SEG_UID = "1.2.840.10008.5.1.4.1.1.66.4"


# --------------------------------------------------------------------------------------
# builders of small DICOM files
# --------------------------------------------------------------------------------------


def _base(sop_class: str, modality: str):
    from pydicom.dataset import Dataset, FileMetaDataset
    from pydicom.uid import ExplicitVRLittleEndian, generate_uid

    meta = FileMetaDataset()
    meta.MediaStorageSOPClassUID = sop_class
    meta.MediaStorageSOPInstanceUID = generate_uid()
    meta.TransferSyntaxUID = ExplicitVRLittleEndian
    ds = Dataset()
    ds.file_meta = meta
    ds.SOPClassUID = sop_class
    ds.SOPInstanceUID = meta.MediaStorageSOPInstanceUID
    ds.Modality = modality
    ds.PatientName = "Test^Phantom"
    return ds


def make_rtstruct(path, rois, *, modality="RTSTRUCT"):
    """Write an RTSTRUCT.  ``rois``: list of dicts with ``number``, ``name``, optional
    ``color`` and ``contours``: a list of ``(geometric type, (n, 3) points)``."""
    from pydicom.dataset import Dataset

    ds = _base(RTSTRUCT_UID, modality)
    ds.StructureSetLabel = "test"
    ssroi, roic = [], []
    for r in rois:
        item = Dataset()
        item.ROINumber = r["number"]
        item.ROIName = r["name"]
        ssroi.append(item)
        rc = Dataset()
        rc.ReferencedROINumber = r["number"]
        if r.get("color") is not None:
            rc.ROIDisplayColor = list(r["color"])
        seq = []
        for kind, pts in r["contours"]:
            c = Dataset()
            pts = np.asarray(pts, dtype=float)
            c.ContourGeometricType = kind
            c.NumberOfContourPoints = len(pts)
            c.ContourData = [f"{v:.6f}" for v in pts.ravel()]
            seq.append(c)
        rc.ContourSequence = seq
        roic.append(rc)
    ds.StructureSetROISequence = ssroi
    ds.ROIContourSequence = roic
    ds.save_as(path, enforce_file_format=True)
    return Path(path)


def make_seg(path, frames, *, orientation=(1, 0, 0, 0, 1, 0), pixel_spacing=(0.5, 0.25),
             spacing_between=None, thickness=None, segments=None, seg_type="BINARY",
             max_fractional=None):
    """Write a SEG.  ``frames``: list of ``(segment number, image position, (rows, cols)
    mask)``; for LABELMAP the segment number is ignored and the mask holds labels."""
    from pydicom.dataset import Dataset
    from pydicom.pixels import pack_bits

    ds = _base(SEG_UID, "SEG")
    masks = np.stack([np.asarray(m) for _, _, m in frames])
    ds.SegmentationType = seg_type
    ds.Rows, ds.Columns = masks.shape[1:]
    ds.NumberOfFrames = len(frames)
    ds.SamplesPerPixel = 1
    ds.PhotometricInterpretation = "MONOCHROME2"
    ds.PixelRepresentation = 0
    if seg_type == "BINARY":
        ds.BitsAllocated, ds.BitsStored, ds.HighBit = 1, 1, 0
        ds.PixelData = pack_bits(masks.astype(np.uint8))
    else:
        ds.BitsAllocated, ds.BitsStored, ds.HighBit = 8, 8, 7
        ds.PixelData = masks.astype(np.uint8).tobytes()
        if max_fractional is not None:
            ds.MaximumFractionalValue = max_fractional
    seg_seq = []
    for num, label in (segments or {}).items():
        s = Dataset()
        s.SegmentNumber = num
        s.SegmentLabel = label
        seg_seq.append(s)
    ds.SegmentSequence = seg_seq
    shared = Dataset()
    po = Dataset()
    po.ImageOrientationPatient = [f"{v:.6f}" for v in orientation]
    shared.PlaneOrientationSequence = [po]
    pm = Dataset()
    pm.PixelSpacing = list(pixel_spacing)
    if spacing_between is not None:
        pm.SpacingBetweenSlices = spacing_between
    if thickness is not None:
        pm.SliceThickness = thickness
    shared.PixelMeasuresSequence = [pm]
    per = []
    for num, pos, _ in frames:
        f = Dataset()
        pp = Dataset()
        pp.ImagePositionPatient = [f"{v:.6f}" for v in pos]
        f.PlanePositionSequence = [pp]
        if seg_type != "LABELMAP":
            si = Dataset()
            si.ReferencedSegmentNumber = num
            f.SegmentIdentificationSequence = [si]
        per.append(f)
    ds.SharedFunctionalGroupsSequence = [shared]
    ds.PerFrameFunctionalGroupsSequence = per
    ds.save_as(path, enforce_file_format=True)
    return Path(path)


def circle(r, n=200, *, centre=(0.0, 0.0), z=None, ccw=True):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    if not ccw:
        t = -t
    pts = np.c_[centre[0] + r * np.cos(t), centre[1] + r * np.sin(t)]
    return pts if z is None else np.c_[pts, np.full(n, float(z))]


def square(h, *, centre=(0.0, 0.0), ccw=True):
    cx, cy = centre
    pts = np.array([[cx - h, cy - h], [cx + h, cy - h], [cx + h, cy + h], [cx - h, cy + h]])
    return pts if ccw else pts[::-1]


# --------------------------------------------------------------------------------------
# contours_from_loops
# --------------------------------------------------------------------------------------


def test_nested_squares_oriented_and_exact():
    # outer given clockwise with its first point repeated, hole given counter-clockwise
    outer = np.vstack([square(3.0, ccw=False), square(3.0, ccw=False)[:1]])
    cs = contours_from_loops([square(1.0), outer], sample_spacing=0.5)
    assert [(c.depth, c.parent, c.is_hole) for c in cs] == [(0, -1, False), (1, 0, True)]
    # a step that divides the sides puts samples on the corners: areas are exact
    assert cs[0].area == pytest.approx(36.0, abs=1e-12)
    assert cs[1].area == pytest.approx(-4.0, abs=1e-12)
    assert [len(c.points) for c in cs] == [48, 16]
    for c in cs:
        assert not c.points.flags.writeable
        steps = np.linalg.norm(np.roll(c.points, -1, 0) - c.points, axis=1)
        np.testing.assert_allclose(steps, 0.5, atol=1e-12)


def test_degenerate_loops_dropped():
    loops = [
        np.array([[0.0, 0.0], [1.0, 0.0]]),                       # two points
        np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]]),           # collinear: zero area
        np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [1.0, 0.0]]),  # two distinct points
        np.empty((0, 2)),
        square(2.0),
    ]
    cs = contours_from_loops(loops, sample_spacing=0.25)
    assert len(cs) == 1 and cs[0].area == pytest.approx(16.0, abs=1e-12)
    assert contours_from_loops(loops[:4], sample_spacing=0.25) == []


def test_repeated_points_do_not_change_the_loop():
    sq = square(2.0)
    doubled = np.repeat(sq, 3, axis=0)
    a = contours_from_loops([sq], sample_spacing=0.5)[0]
    b = contours_from_loops([doubled], sample_spacing=0.5)[0]
    np.testing.assert_array_equal(a.points, b.points)


def _blob_mask():
    rng = np.random.default_rng(3)
    yy, xx = np.mgrid[0:60, 0:70]
    m = (xx - 20) ** 2 + (yy - 25) ** 2 < 15 ** 2
    m &= ~((xx - 20) ** 2 + (yy - 25) ** 2 < 8 ** 2)   # a ring: outer + hole
    m |= (xx - 20) ** 2 + (yy - 25) ** 2 < 3 ** 2      # an island in the hole
    m |= (np.abs(xx - 55) < 9) & (np.abs(yy - 15) < 6)  # a box
    m |= (xx - 55) ** 2 + (yy - 45) ** 2 < 5.5 ** 2     # a smaller disk
    assert rng is not None
    return m


def test_order_and_nesting_as_slice_contours():
    """Loops shuffled and reversed come back in the order, nesting and orientation of
    slice_contours, with the same areas."""
    m = _blob_mask()
    ref = slice_contours(m, spacing=(0.5, 0.7), smooth=False, resample=False)
    assert [c.depth for c in ref] == [0, 1, 2, 0, 0]
    loops = [c.points[::-1] if k % 2 else c.points for k, c in enumerate(ref)]
    perm = [3, 1, 4, 0, 2]
    got = contours_from_loops([loops[i] for i in perm], sample_spacing=0.01)
    assert [(c.depth, c.parent) for c in got] == [(c.depth, c.parent) for c in ref]
    for g, r in zip(got, ref):
        # resampling a polygon at a step of 0.01 mm cuts its corners by O(step^2)
        assert g.area == pytest.approx(r.area, rel=1e-4)
        assert np.sign(signed_area(g.points)) == np.sign(r.area)


def test_nesting_by_cover_agrees_with_point_in_polygon_nesting():
    from slicerecon.contours.slices import _nesting_by_cover

    m = _blob_mask()
    loops = [c.points for c in slice_contours(m, smooth=False, resample=False)]
    area = np.abs([signed_area(l) for l in loops])
    d1, p1 = _nesting(loops, area)
    d2, p2 = _nesting_by_cover(loops, area)
    np.testing.assert_array_equal(d1, d2)
    np.testing.assert_array_equal(p1, p2)


@settings(max_examples=40, deadline=None)
@given(radii=st.lists(st.floats(1.0, 50.0), min_size=1, max_size=6, unique=True),
       flips=st.lists(st.booleans(), min_size=6, max_size=6),
       perm_seed=st.integers(0, 2**31 - 1),
       shift=st.tuples(st.floats(-100, 100), st.floats(-100, 100)))
def test_concentric_circles_nest_by_radius(radii, flips, perm_seed, shift):
    radii = sorted(radii, reverse=True)
    if len(radii) > 1 and np.min(-np.diff(radii)) < 0.2:
        return  # circles closer than the chord error of 64-gons could touch
    loops = [circle(r, 64, centre=shift, ccw=f) for r, f in zip(radii, flips)]
    order = np.random.default_rng(perm_seed).permutation(len(loops))
    cs = contours_from_loops([loops[i] for i in order], sample_spacing=0.5)
    assert [c.depth for c in cs] == list(range(len(radii)))
    assert [c.parent for c in cs] == list(range(-1, len(radii) - 1))
    for c, r in zip(cs, radii):
        assert np.sign(c.area) == (1 if c.depth % 2 == 0 else -1)
        # m samples on a 64-gon of radius r: at most the 64-gon's area, and short of it by
        # about the chord error of an m-gon, (2 pi / m)^2 / 6 of the area
        poly = 0.5 * 64 * r * r * np.sin(2 * np.pi / 64)
        m = len(c.points)
        assert m == max(3, round(curve_length(circle(r, 64)) / 0.5))
        assert poly * (1 - 1.2 * (2 * np.pi / m) ** 2 / 6) <= abs(c.area) <= poly * (1 + 1e-9)


def test_keyhole_becomes_outer_and_hole():
    # outer 10 x 10, a channel of zero width at x = 5 in to a 4 x 4 hole
    keyhole = np.array([(0, 0), (5, 0), (5, 3), (3, 3), (3, 7), (7, 7), (7, 3), (5, 3), (5, 0),
                        (10, 0), (10, 10), (0, 10)], dtype=float)
    island = square(1.0, centre=(5, 5))
    cs = contours_from_loops([keyhole, island], sample_spacing=0.5)
    assert [(c.depth, c.parent) for c in cs] == [(0, -1), (1, 0), (2, 1)]
    np.testing.assert_allclose([c.area for c in cs], [100.0, -16.0, 4.0], atol=1e-9)
    # the region is what the keyhole polygon encloses (84) with the island added back
    assert sum(c.area for c in cs) == pytest.approx(84.0 + 4.0, abs=1e-9)


def test_figure_eight_becomes_two_loops():
    eight = np.array([(0, 0), (2, 2), (2, 0), (0, 2)], dtype=float)
    cs = contours_from_loops([eight], sample_spacing=0.1)
    assert [(c.depth, c.parent) for c in cs] == [(0, -1), (0, -1)]
    assert all(c.area > 0 for c in cs)
    assert sum(c.area for c in cs) == pytest.approx(2.0, rel=2e-3)  # corners cut at step 0.1


def test_overlapping_loops_by_even_odd_rule():
    a, b = square(1.0, centre=(1, 1)), square(1.0, centre=(2, 2))
    cs = contours_from_loops([a, b], sample_spacing=0.25)
    # symmetric difference: 4 + 4 - 2 * 1
    assert sum(c.area for c in cs) == pytest.approx(6.0, abs=1e-9)
    assert all(c.depth == 0 for c in cs) and len(cs) == 2


def test_smooth_matches_slice_contours_in_mm():
    """Smoothing given loops at resolution = the pixel does what slice_contours does."""
    yy, xx = np.mgrid[0:40, 0:50]
    m = (xx - 24) ** 2 / 15 ** 2 + (yy - 19) ** 2 / 11 ** 2 < 1
    dy, dx = 0.6, 0.6
    raw = slice_contours(m, spacing=(dy, dx), offset=(3.0, -2.0), smooth=False, resample=False)
    ref = slice_contours(m, spacing=(dy, dx), offset=(3.0, -2.0), smooth=True, sample_spacing=0.4)
    got = contours_from_loops([raw[0].points], sample_spacing=0.4, smooth=True, resolution=dx)
    assert len(got) == len(ref) == 1
    np.testing.assert_allclose(got[0].points, ref[0].points, atol=1e-9)
    # and the smoothing moved no point more than half the resolution from the polygon
    from slicerecon.contours.curves import closest_points

    _, dist, _, _ = closest_points(got[0].points, raw[0].points)
    assert dist.max() <= 0.5 * dx + 1e-9
    # without smoothing the staircase stays: the loop is longer (50.2 against 48.9 mm)
    unsmoothed = contours_from_loops([raw[0].points], sample_spacing=0.4)
    assert curve_length(unsmoothed[0].points) > curve_length(got[0].points) + 1.0


def test_coarse_resampling_that_would_cross_falls_back():
    """A hole 0.1 mm inside its outer loop: at a 5 mm step the two resampled polygons cross,
    so both keep their given points; a lone loop is resampled as asked."""
    from slicerecon.contours.slices import _crossing_loops

    outer, hole = circle(10.0, 400), circle(9.9, 400)
    cs = contours_from_loops([outer, hole], sample_spacing=5.0)
    assert [len(c.points) for c in cs] == [400, 400]
    assert not _crossing_loops([c.points for c in cs]).any()
    np.testing.assert_array_equal(cs[0].points, outer)
    np.testing.assert_array_equal(cs[1].points, hole[::-1][np.r_[-1, :399]])  # reversed, same start
    # smoothing falls back the same way
    cs = contours_from_loops([outer, hole], sample_spacing=5.0, smooth=True, resolution=0.5)
    assert [len(c.points) for c in cs] == [400, 400]
    assert len(contours_from_loops([outer], sample_spacing=5.0)[0].points) == 13


def test_contours_from_loops_bad_input():
    with pytest.raises(CurveError, match=r"loops\[0\] must be \(n, 2\) float; got shape \(4, 3\)"):
        contours_from_loops([np.zeros((4, 3))], sample_spacing=1.0)
    with pytest.raises(CurveError, match="NaN"):
        contours_from_loops([np.array([[0, 0], [1, np.nan], [0, 1]])], sample_spacing=1.0)
    with pytest.raises(CurveError, match=r"loops\[1\]"):
        contours_from_loops([square(1.0), "abc"], sample_spacing=1.0)
    for bad in (0, -1.0, np.inf, None, "x"):
        with pytest.raises(SpacingError, match="sample_spacing"):
            contours_from_loops([square(1.0)], sample_spacing=bad)
    with pytest.raises(SpacingError, match="resolution"):
        contours_from_loops([square(1.0)], sample_spacing=1.0, smooth=True, resolution=-2)


# --------------------------------------------------------------------------------------
# RTSTRUCT, synthetic
# --------------------------------------------------------------------------------------


@pytest.fixture
def body_rtstruct(tmp_path):
    """ROI 1 'Body': z = 0 a disk r 10 with a hole r 4 (both drawn CCW), z = 2 two disks,
    z = 7 one disk with its first point repeated, plus one POINT; ROI 2 'Marker': POINTs."""
    z7 = circle(6.0, z=7.0)
    contours = [
        ("CLOSED_PLANAR", circle(4.0, z=0.0)),
        ("CLOSED_PLANAR", circle(10.0, z=0.0)),
        ("CLOSED_PLANAR", circle(3.0, centre=(-5, 0), z=2.0)),
        ("POINT", np.array([[1.0, 2.0, 3.0]])),
        ("CLOSED_PLANAR", circle(3.0, centre=(5, 0), z=2.0 + 2e-4)),  # same plane
        ("CLOSED_PLANAR", np.vstack([z7, z7[:1]])),
    ]
    rois = [
        {"number": 4, "name": "Body", "color": (10, 200, 30), "contours": contours},
        {"number": 9, "name": "Marker", "contours": [("POINT", np.array([[0.0, 0.0, 0.0]]))] * 2},
    ]
    return make_rtstruct(tmp_path / "body.dcm", rois)


def test_rtstruct_planes_holes_and_uneven_gaps(body_rtstruct):
    with pytest.warns(DicomWarning, match=r"body.dcm: ROI 'Body': skipped 1 POINT"):
        rs = read_rtstruct(body_rtstruct)
    assert rs.names == ["Body", "Marker"]
    body, marker = rs.rois
    assert (body.number, body.color, marker.number, marker.color) == (4, (10, 200, 30), 9, None)
    assert body.n_planes == 3 and body.n_contours == 5
    np.testing.assert_allclose(body.z, [0.0, 2.0, 7.0], atol=1e-3)
    np.testing.assert_allclose(body.gaps, [2.0, 5.0], atol=1e-3)
    assert body.uneven
    assert [len(p) for p in body.loops] == [2, 2, 1]
    assert len(body.loops[2][0]) == 200  # closing point dropped
    assert body.skipped == {"POINT": 1} and marker.skipped == {"POINT": 2}
    assert marker.n_planes == 0

    sc = roi_contours(body, sample_spacing=0.2)
    assert sc.label == 4
    np.testing.assert_allclose(sc.z, body.z)
    assert sc.spacing == (pytest.approx(3.5, abs=1e-3), 0.2, 0.2)
    assert [[c.depth for c in s] for s in sc.slices] == [[0, 1], [0, 0], [0]]
    # areas of the 200-gons, kept by resampling at 0.2 mm to within the chord error of
    # the m-gon of the samples, (2 pi / m)^2 / 6 of the area
    poly = lambda r: 0.5 * 200 * r * r * np.sin(2 * np.pi / 200)  # noqa: E731
    want = [[poly(10), -poly(4)], [poly(3), poly(3)], [poly(6)]]
    for s, w in zip(sc.slices, want):
        for c, a in zip(s, w):
            m = len(c.points)
            assert abs(a) * (1 - 1.2 * (2 * np.pi / m) ** 2 / 6) <= abs(c.area) <= abs(a) * (1 + 1e-6)
            assert np.sign(c.area) == np.sign(a)
    # the second plane's two disks: the one at x = -5 first (equal areas keep input order)
    assert sc.slices[1][0].points[:, 0].mean() == pytest.approx(-5.0, abs=1e-6)


def test_rtstruct_default_sample_spacing(body_rtstruct):
    with pytest.warns(DicomWarning):
        body = read_rtstruct(body_rtstruct).rois[0]
    # 200 points per circle: perimeter / n = 2 pi r / 200 for r = 4, 10, 3, 3, 6
    want = np.median(2 * np.pi * np.array([4, 10, 3, 3, 6]) / 200) * np.sin(np.pi / 200) / (np.pi / 200)
    assert body.default_sample_spacing() == pytest.approx(max(want, 0.25), rel=1e-9)
    sc = roi_contours(body)
    assert sc.spacing[1] == sc.spacing[2] == 0.25  # clipped from below
    assert default_sample_spacing([square(50.0)]) == 2.0  # clipped from above
    assert default_sample_spacing([square(0.1)]) == 0.25
    assert default_sample_spacing([circle(5.0, 50)]) == pytest.approx(
        2 * 50 * 5 * np.sin(np.pi / 50) / 50)


def test_select_roi(body_rtstruct):
    with pytest.warns(DicomWarning):
        rs = read_rtstruct(body_rtstruct)
    assert select_roi(rs, "Body") is rs.rois[0]
    assert select_roi(rs, "body") is rs.rois[0]
    assert select_roi(rs, 4) is rs.rois[0]
    assert rs.roi("Body") is rs.rois[0]
    with pytest.raises(LabelError) as e:
        select_roi(rs, "Liver")
    msg = str(e.value)
    assert msg.startswith("body.dcm: no ROI 'Liver'; ROIs with closed planar contours: 'Body' (4)")
    assert "\n" not in msg
    with pytest.raises(LabelError, match=r"body.dcm: ROI 'Marker' has no closed planar contours \(2 POINT\)"):
        select_roi(rs, "Marker")
    with pytest.raises(LabelError, match="no ROI number 5"):
        select_roi(rs, 5)


def test_rtstruct_of_reads_the_file_once(body_rtstruct, tmp_path, monkeypatch):
    """``rtstruct_of``: the structure set ``read_rtstruct`` gives, from one read of the file;
    None for a SEG, a NIfTI or a folder; the CLI, view and batch go through it."""
    import pydicom

    from slicerecon.cli import app as cli
    from slicerecon.batch import probe_file
    from slicerecon.io.rtstruct import rtstruct_of

    reads = []
    real = pydicom.dcmread

    def counting(*a, **k):
        reads.append(a[0])
        return real(*a, **k)

    monkeypatch.setattr(pydicom, "dcmread", counting)
    with pytest.warns(DicomWarning):
        rt, ref = rtstruct_of(body_rtstruct), read_rtstruct(body_rtstruct)
    assert len(reads) == 2
    assert [(r.number, r.name, r.color, r.n_planes, r.n_contours) for r in rt.rois] == \
        [(r.number, r.name, r.color, r.n_planes, r.n_contours) for r in ref.rois]
    for a, b in zip(rt.rois[0].loops, ref.rois[0].loops):
        for la, lb in zip(a, b):
            np.testing.assert_array_equal(la, lb)
    seg = make_seg(tmp_path / "seg.dcm", [(1, (0, 0, 0), np.ones((8, 8)))])
    (tmp_path / "x.nii.gz").write_bytes(b"not dicom")
    assert rtstruct_of(seg) is None and rtstruct_of(tmp_path / "x.nii.gz") is None
    assert rtstruct_of(tmp_path) is None
    # one read per command: the CLI's scene (colours from the ROIs) and batch's probe
    reads.clear()
    with pytest.warns(DicomWarning):
        assert probe_file(str(body_rtstruct))["kind"] == "rtstruct"
    assert len(reads) == 1
    tall = make_rtstruct(tmp_path / "tall.dcm", [
        {"number": 2, "name": "Tall", "color": (9, 99, 199),
         "contours": [("CLOSED_PLANAR", circle(4.0, n=48, z=z)) for z in (0.0, 2.0)]}])
    reads.clear()
    out = tmp_path / "s.vtp"
    assert cli.main([str(tall), "-o", str(out), "--scene", "--method", "linear", "-q"]) == 0
    assert len(reads) == 1
    from slicerecon.io.scene import read_scene

    (m,) = read_scene(out)
    assert (m.info["label"], m.info["label_name"], m.info["color"]) == (2, "Tall", (9, 99, 199))
    bad = tmp_path / "corrupt.dcm"
    data = tall.read_bytes()
    bad.write_bytes(data[: len(data) // 2])
    with pytest.raises(InputFileError, match="^corrupt.dcm: (cannot read|malformed or truncated)"):
        rtstruct_of(bad)


def test_rtstruct_ambiguous_name(tmp_path):
    disk = [("CLOSED_PLANAR", circle(3.0, z=0.0)), ("CLOSED_PLANAR", circle(3.0, z=1.0))]
    p = make_rtstruct(tmp_path / "twice.dcm", [{"number": 1, "name": "GTV", "contours": disk},
                                                {"number": 2, "name": "GTV", "contours": disk}])
    rs = read_rtstruct(p)
    with pytest.raises(LabelError, match="twice.dcm: ROI 'GTV' names ROIs 1, 2; choose one by ROI number"):
        select_roi(rs, "GTV")
    assert select_roi(rs, 2).number == 2


def test_rtstruct_only_points(tmp_path):
    p = make_rtstruct(tmp_path / "points.dcm", [
        {"number": 1, "name": "Markers", "contours": [("POINT", np.zeros((1, 3)))] * 3},
        {"number": 2, "name": "Line", "contours": [("OPEN_PLANAR", circle(2.0, 10, z=0.0))]},
    ])
    with pytest.raises(InputFileError) as e:
        read_rtstruct(p)
    assert str(e.value) == ("points.dcm: no ROI with closed planar contours (2 ROI(s); "
                            "3 POINT, 1 OPEN_PLANAR)")


def test_rtstruct_oblique_and_nonplanar_contours(tmp_path):
    t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    oblique = np.c_[5 * np.cos(t), 5 * np.sin(t), 5 * np.sin(t)]  # in the plane z = y
    p = make_rtstruct(tmp_path / "oblique.dcm", [
        {"number": 1, "name": "Tilted", "contours": [("CLOSED_PLANAR", oblique)]}])
    with pytest.raises(InputFileError, match=r"oblique.dcm: ROI 'Tilted': contour 1: planar but "
                       r"not axial \(plane normal \(0.000, -0.707, 0.707\)"):
        read_rtstruct(p)
    wavy = np.c_[5 * np.cos(t), 5 * np.sin(t), np.cos(3 * t)]
    p = make_rtstruct(tmp_path / "wavy.dcm", [
        {"number": 1, "name": "Wavy", "contours": [("CLOSED_PLANAR", wavy)]}])
    with pytest.raises(InputFileError, match="wavy.dcm: ROI 'Wavy': contour 1: CLOSED_PLANAR but "
                       "not planar"):
        read_rtstruct(p)


def test_rtstruct_malformed_contour_data(tmp_path):
    import pydicom

    p = make_rtstruct(tmp_path / "bad.dcm", [
        {"number": 1, "name": "A", "contours": [("CLOSED_PLANAR", circle(2.0, z=0.0))]}])
    ds = pydicom.dcmread(p)
    ds.ROIContourSequence[0].ContourSequence[0].ContourData = ["1.0"] * 10
    ds.save_as(p, enforce_file_format=True)
    with pytest.raises(InputFileError, match="bad.dcm: ROI 'A': contour 1: Contour Data holds 10 "
                       "numbers, not a multiple of 3"):
        read_rtstruct(p)


def test_rtstruct_degenerate_contour_counted(tmp_path):
    contours = [("CLOSED_PLANAR", circle(2.0, z=0.0)), ("CLOSED_PLANAR", circle(2.0, z=1.0)),
                ("CLOSED_PLANAR", np.array([[0.0, 0, 2], [1.0, 0, 2], [0.0, 0, 2]]))]
    p = make_rtstruct(tmp_path / "deg.dcm", [{"number": 1, "name": "A", "contours": contours}])
    with pytest.warns(DicomWarning, match="skipped 1 degenerate"):
        roi = read_rtstruct(p).rois[0]
    assert roi.n_planes == 2 and roi.skipped == {"degenerate": 1}


def test_rtstruct_single_plane_cannot_be_stacked(tmp_path):
    p = make_rtstruct(tmp_path / "one.dcm", [
        {"number": 3, "name": "Flat", "contours": [("CLOSED_PLANAR", circle(2.0, z=4.0))]}])
    roi = read_rtstruct(p).roi("Flat")
    with pytest.raises(VolumeError, match="one.dcm: ROI 'Flat': closed planar contours on 1 plane"):
        roi_contours(roi)


def test_not_an_rtstruct_and_not_dicom(tmp_path):
    p = make_seg(tmp_path / "seg.dcm", [(1, (0, 0, 0), np.ones((8, 8)))])
    with pytest.raises(InputFileError, match=r"^seg.dcm: not an RTSTRUCT \(Modality SEG\); it is a "
                       "DICOM SEG"):
        read_rtstruct(p)
    junk = tmp_path / "junk.dcm"
    junk.write_bytes(np.random.default_rng(0).integers(0, 256, 3000, dtype=np.uint8).tobytes())
    for reader in (read_rtstruct, read_dicom_seg, read_dicom_volume):
        with pytest.raises(InputFileError, match=r"^junk.dcm: not a DICOM file"):
            reader(junk)
    with pytest.raises(InputFileError, match="^missing.dcm: no such file"):
        read_rtstruct(tmp_path / "missing.dcm")
    with pytest.raises(InputFileError, match="is a folder"):
        read_rtstruct(tmp_path)
    assert not is_dicom_file(junk) and not is_dicom_file(tmp_path) and is_dicom_file(p)


@pytest.mark.parametrize("reader", ["rtstruct", "seg"])
def test_truncated_dicom_is_one_line_error(tmp_path, body_rtstruct, reader):
    """pydicom reads lazily and stops quietly at a truncation; wherever the file is cut, the
    reader gives a one-line InputFileError naming the file."""
    if reader == "rtstruct":
        src, read = body_rtstruct, read_rtstruct
    else:
        a, b = _seg_masks()
        src = make_seg(tmp_path / "src.dcm", [(1, (0, 0, 0.0), a), (2, (0, 0, 1.0), b)],
                       segments={1: "A", 2: "B"})
        read = read_dicom_seg
    data = src.read_bytes()
    cut = tmp_path / "cut.dcm"
    for frac in (0.02, 0.1, 0.3, 0.5, 0.7, 0.9, 0.99):
        cut.write_bytes(data[: int(len(data) * frac)])
        with pytest.raises(InputFileError) as e:
            read(cut)
        msg = str(e.value)
        assert msg.startswith("cut.dcm: ") and "\n" not in msg, msg


# --------------------------------------------------------------------------------------
# DICOM SEG, synthetic
# --------------------------------------------------------------------------------------


def _seg_masks():
    a = np.zeros((8, 16), np.uint8)
    a[2:6, 3:10] = 1
    b = np.zeros((8, 16), np.uint8)
    b[4:8, 8:14] = 1          # overlaps a in rows 4-5, cols 8-9: 4 voxels
    return a, b


def test_seg_two_segments_geometry_overlap_and_gap(tmp_path):
    """A sagittal SEG: rows run along -z, columns along +y; frames out of order, two segments
    overlapping on one plane, a plane left out."""
    a, b = _seg_masks()
    row_dir, col_dir = np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, -1.0])
    normal = np.cross(row_dir, col_dir)  # (-1, 0, 0)
    base = np.array([10.0, -20.0, 30.0])
    pos = lambda k: base + 1.5 * k * normal  # noqa: E731
    frames = [(2, pos(1), b), (1, pos(0), a), (1, pos(1), a), (2, pos(3), b)]
    p = make_seg(tmp_path / "two.dcm", frames, orientation=(*row_dir, *col_dir),
                 pixel_spacing=(0.5, 0.25), spacing_between=1.5,
                 segments={1: "Liver", 2: "Spleen"})
    with pytest.warns(DicomWarning, match=r"two.dcm: segments overlap in 4 voxel\(s\)"):
        vol = read_dicom_seg(p)
    assert vol.shape == (4, 8, 16)
    assert vol.spacing == pytest.approx((1.5, 0.5, 0.25))
    assert vol.label_names == {1: "Liver", 2: "Spleen"}
    np.testing.assert_allclose(vol.direction, np.column_stack([row_dir, col_dir, normal]))
    np.testing.assert_allclose(vol.origin, base)
    want = np.zeros((4, 8, 16), np.uint8)
    want[0][a == 1] = 1
    want[1][a == 1] = 1
    want[1][b == 1] = 2  # the higher segment wins
    want[3][b == 1] = 2
    np.testing.assert_array_equal(vol.labels, want)
    assert vol.voxel_counts() == {1: 2 * a.sum() - 4, 2: 2 * b.sum()}
    # every labelled voxel sits where DICOM puts its pixel: IPP + c dx row + r dy col
    k, r, c = np.nonzero(vol.labels)
    frame = np.c_[c * 0.25, r * 0.5, k * 1.5] + vol.frame_origin
    want_phys = pos(0)[None] + np.outer(c * 0.25, row_dir) + np.outer(r * 0.5, col_dir) \
        + np.outer(k * 1.5, normal)
    np.testing.assert_allclose(vol.to_physical(frame), want_phys, atol=1e-9)


def test_seg_uneven_positions(tmp_path):
    a, _ = _seg_masks()
    frames = [(1, (0, 0, 0.0), a), (1, (0, 0, 1.0), a), (1, (0, 0, 2.5), a)]
    p = make_seg(tmp_path / "uneven.dcm", frames, segments={1: "A"})
    with pytest.raises(SpacingError) as e:
        read_dicom_seg(p)
    assert str(e.value) == ("uneven.dcm: slices at 1 and 2.5 mm along the normal are 1.5 mm "
                            "apart, not a multiple of the slice spacing 1 mm; slicerecon needs "
                            "slices on a regular grid")


def test_seg_declared_spacing_disagrees(tmp_path):
    a, _ = _seg_masks()
    frames = [(1, (0, 0, 0.0), a), (1, (0, 0, 2.0), a)]
    p = make_seg(tmp_path / "disagree.dcm", frames, spacing_between=1.0)
    with pytest.warns(DicomWarning, match="Spacing Between Slices is 1 mm but the frames are 2 mm apart"):
        vol = read_dicom_seg(p)
    assert vol.shape[0] == 2 and vol.spacing[0] == pytest.approx(2.0)


def test_seg_single_frame(tmp_path):
    a, _ = _seg_masks()
    p = make_seg(tmp_path / "one.dcm", [(1, (0, 0, 5.0), a)], spacing_between=2.0, thickness=3.0)
    with pytest.warns(SpacingWarning, match="one.dcm: all frames lie on one plane; dz = 2 mm from SpacingBetweenSlices"):
        vol = read_dicom_seg(p)
    assert vol.shape == (1, 8, 16) and vol.spacing[0] == 2.0
    p = make_seg(tmp_path / "bare.dcm", [(1, (0, 0, 5.0), a)])
    with pytest.warns(SpacingWarning, match="assumed dz = 1 mm"):
        assert read_dicom_seg(p).spacing[0] == 1.0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert read_dicom_seg(p, spacing=(4, 1, 1)).spacing == (4.0, 1.0, 1.0)


def test_seg_fractional_thresholded(tmp_path):
    frac = np.zeros((8, 16), np.uint8)
    frac[1, 1:6] = [0, 99, 100, 101, 200]
    frames = [(1, (0, 0, 0.0), frac), (1, (0, 0, 1.0), frac)]
    p = make_seg(tmp_path / "frac.dcm", frames, seg_type="FRACTIONAL", max_fractional=200)
    with pytest.warns(DicomWarning, match="FRACTIONAL SEG; voxels of value >= 100"):
        vol = read_dicom_seg(p)
    np.testing.assert_array_equal(vol.labels[0, 1, :7], [0, 0, 0, 1, 1, 1, 0])


def test_seg_labelmap(tmp_path):
    lab = np.zeros((8, 16), np.uint8)
    lab[1:3, 1:4] = 3
    lab[5:7, 9:12] = 7
    frames = [(0, (0, 0, 0.0), lab), (0, (0, 0, 1.0), lab[::-1])]
    p = make_seg(tmp_path / "lab.dcm", frames, seg_type="LABELMAP", segments={3: "a", 7: "b"})
    vol = read_dicom_seg(p)
    np.testing.assert_array_equal(vol.labels, np.stack([lab, lab[::-1]]))
    assert vol.voxel_counts() == {3: 12, 7: 12} and vol.label_names == {3: "a", 7: "b"}


def test_seg_bad_files(tmp_path):
    import pydicom

    a, _ = _seg_masks()
    p = make_seg(tmp_path / "noorient.dcm", [(1, (0, 0, 0.0), a), (1, (0, 0, 1.0), a)])
    ds = pydicom.dcmread(p)
    del ds.SharedFunctionalGroupsSequence[0].PlaneOrientationSequence
    ds.save_as(p, enforce_file_format=True)
    with pytest.raises(InputFileError, match=r"noorient.dcm: frame 1 has no Image Orientation \(Patient\)"):
        read_dicom_seg(p)

    p = make_seg(tmp_path / "noseg.dcm", [(1, (0, 0, 0.0), a)])
    ds = pydicom.dcmread(p)
    del ds.PerFrameFunctionalGroupsSequence[0].SegmentIdentificationSequence
    ds.save_as(p, enforce_file_format=True)
    with pytest.raises(InputFileError, match="noseg.dcm: frame 1 has no Referenced Segment Number"):
        read_dicom_seg(p)

    p = make_seg(tmp_path / "shift.dcm", [(1, (0, 0, 0.0), a), (1, (3.0, 0, 1.0), a)])
    with pytest.raises(InputFileError, match="shift.dcm: frames are shifted in their plane by up to 3 mm"):
        read_dicom_seg(p)

    p = make_seg(tmp_path / "empty.dcm", [(1, (0, 0, 0.0), 0 * a), (1, (0, 0, 1.0), 0 * a)])
    with pytest.raises(VolumeError, match="empty.dcm: no foreground"):
        read_dicom_seg(p)

    body = make_rtstruct(tmp_path / "rt.dcm", [
        {"number": 1, "name": "A", "contours": [("CLOSED_PLANAR", circle(2.0, z=0.0))]}])
    with pytest.raises(InputFileError, match=r"^rt.dcm: not a DICOM SEG \(Modality RTSTRUCT\); read "
                       "its contours with read_rtstruct"):
        read_dicom_seg(body)


def test_read_dicom_volume_dispatch(tmp_path):
    a, _ = _seg_masks()
    seg = make_seg(tmp_path / "seg", [(1, (0, 0, 0.0), a), (1, (0, 0, 1.0), a)],
                   segments={1: "A"})  # no extension
    assert is_dicom_file(seg) and dicom_modality(seg) == "SEG"
    vol = read_dicom_volume(seg, spacing=(2.0, 1.0, 1.0))
    assert vol.spacing == (2.0, 1.0, 1.0) and vol.voxel_counts() == {1: 2 * a.sum()}
    rt = make_rtstruct(tmp_path / "rt.dcm", [
        {"number": 1, "name": "A", "contours": [("CLOSED_PLANAR", circle(2.0, z=0.0))]}])
    with pytest.raises(InputFileError, match="^rt.dcm: an RTSTRUCT holds contours, not a label map; "
                       "read it with read_rtstruct"):
        read_dicom_volume(rt)
    ct = make_rtstruct(tmp_path / "ct.dcm", [], modality="CT")
    with pytest.raises(InputFileError, match="^ct.dcm: a CT image, not a segmentation"):
        read_dicom_volume(ct)
    other = make_rtstruct(tmp_path / "reg.dcm", [], modality="REG")
    with pytest.raises(InputFileError, match="^reg.dcm: DICOM Modality REG is not a segmentation"):
        read_dicom_volume(other)
    for err in (InputFileError, LabelError, SpacingError, VolumeError):
        assert issubclass(err, SliceReconError)


# --------------------------------------------------------------------------------------
# the SEG reader's steps, one by one
# --------------------------------------------------------------------------------------


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_frames=st.integers(1, 8))
def test_seg_segment_labels_higher_number_wins(seed, n_frames):
    """Whatever the order of the frames, a voxel takes the highest segment that covers it,
    and the overlap count is, summed over voxels, the distinct segments covering it less 1."""
    from slicerecon.io.seg import _segment_labels

    rng = np.random.default_rng(seed)
    masks = rng.random((n_frames, 3, 4)) < 0.5
    segs = rng.integers(1, 5, n_frames).tolist()
    k_of_frame = rng.integers(0, 2, n_frames)
    labels, overlap = _segment_labels(masks, segs, k_of_frame, 3, "s.dcm")
    assert labels.shape == (3, 3, 4) and labels.dtype == np.uint8
    want = np.zeros((3, 3, 4), int)
    distinct = np.zeros((3, 3, 4), int)
    for seg in set(segs):
        covered = np.zeros((3, 3, 4), bool)
        for f in np.flatnonzero(np.array(segs) == seg):
            covered[k_of_frame[f]] |= masks[f]
        want[covered] = np.maximum(want[covered], seg)
        distinct += covered
    np.testing.assert_array_equal(labels, want)
    assert overlap == int(np.maximum(distinct - 1, 0).sum())


def test_seg_segment_labels_numbers_and_dtype():
    from slicerecon.io.seg import _segment_labels

    masks = np.ones((2, 1, 1), bool)
    labels, overlap = _segment_labels(masks, [300, 2], np.array([0, 1]), 2, "s.dcm")
    assert labels.dtype == np.uint16 and labels.ravel().tolist() == [300, 2] and overlap == 0
    with pytest.raises(InputFileError, match=r"^s.dcm: Referenced Segment Number must be >= 1; "
                       "got 0$"):
        _segment_labels(masks, [0, 2], np.array([0, 1]), 2, "s.dcm")


def test_seg_slice_spacing_returns_its_warning_to_the_caller():
    """The grid of slice positions; the step gives back the warning it would issue."""
    from slicerecon.io.seg import _slice_spacing

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the step itself issues nothing
        dz, k, w = _slice_spacing(np.array([5.0]), None, None, "s.dcm")
        assert (dz, k.tolist()) == (1.0, [0]) and type(w) is SpacingWarning
        assert str(w) == ("s.dcm: all frames lie on one plane and the file gives no slice "
                          "spacing; assumed dz = 1 mm")
        dz, k, w = _slice_spacing(np.array([5.0]), ("SliceThickness", 3.0), None, "s.dcm")
        assert dz == 3.0 and str(w) == "s.dcm: all frames lie on one plane; dz = 3 mm from SliceThickness"
        dz, k, w = _slice_spacing(np.array([5.0]), ("SliceThickness", 3.0), (4.0, 1.0, 1.0), "s.dcm")
        assert dz == 4.0 and w is None
        s = np.array([-3.0, -1.0, 5.0])
        dz, k, w = _slice_spacing(s, ("SpacingBetweenSlices", 1.0), None, "s.dcm")
        assert dz == 2.0 and k.tolist() == [0, 1, 4] and type(w) is DicomWarning
        assert str(w) == ("s.dcm: Spacing Between Slices is 1 mm but the frames are 2 mm "
                          "apart; used 2 mm")
        for declared in (("SpacingBetweenSlices", 2.01), ("SliceThickness", 1.0), None):
            assert _slice_spacing(s, declared, None, "s.dcm")[2] is None
        with pytest.raises(SpacingError, match=r"^s.dcm: slices at -1 and 5.1 mm along the "
                           r"normal are 6.1 mm apart, not a multiple of the slice spacing 2 mm"):
            _slice_spacing(np.array([-3.0, -1.0, 5.1]), None, None, "s.dcm")


def test_seg_frame_geometry_normalises_and_checks():
    from slicerecon.io.seg import _frame_geometry

    c, s = np.cos(0.3), np.sin(0.3)
    o = np.array([[2 * c, 2 * s, 0.0, 0.0, 0.0, -3.0]] * 3)        # not unit: normalised
    normal = np.cross([c, s, 0.0], [0.0, 0.0, -1.0])
    pos = np.array([1.0, 2.0, 3.0]) + np.outer([0.0, 2.5, 5.0], normal)
    sp = np.array([[0.5, 0.25]] * 3)
    row_dir, col_dir, n, (dy, dx), along = _frame_geometry(o, pos, sp, "g.dcm")
    np.testing.assert_allclose(row_dir, [c, s, 0.0])
    np.testing.assert_allclose(col_dir, [0.0, 0.0, -1.0])
    np.testing.assert_allclose(n, normal)
    np.testing.assert_allclose(np.diff(along), [2.5, 2.5])
    assert (dy, dx) == (0.5, 0.25)
    bad_o = o.copy()
    bad_o[1, 1] += 1e-3
    with pytest.raises(InputFileError, match="^g.dcm: frames have different Image Orientation"):
        _frame_geometry(bad_o, pos, sp, "g.dcm")
    bad_sp = sp.copy()
    bad_sp[2, 0] = 0.6
    with pytest.raises(InputFileError, match="^g.dcm: frames have different Pixel Spacing$"):
        _frame_geometry(o, pos, bad_sp, "g.dcm")
    with pytest.raises(InputFileError, match="^g.dcm: frames are shifted in their plane by up "
                       "to 0.1 mm"):
        _frame_geometry(o, pos + [[0.0] * 3, [0.0] * 3, [0.0, 0.0, 0.1]], sp, "g.dcm")


def test_seg_fractional_threshold_default_is_half_the_pixel_type():
    from slicerecon.io.seg import _binary_masks

    pix = np.array([[[0, 127, 128, 255]]], dtype=np.uint8)
    masks, w = _binary_masks(pix, {}, "FRACTIONAL", "f.dcm")
    assert masks.tolist() == [[[False, False, True, True]]] and type(w) is DicomWarning
    assert "value >= 127.5 (half the maximum 255)" in str(w)
    same, w = _binary_masks(pix, {}, "BINARY", "f.dcm")
    assert same is pix and w is None


def test_seg_warnings_name_the_caller(tmp_path):
    """Split into steps, the reader still issues its warnings at the line that called it."""
    a, b = _seg_masks()
    p = make_seg(tmp_path / "two.dcm", [(1, (0, 0, 0.0), 200 * a), (2, (0, 0, 0.0), 200 * b)],
                 seg_type="FRACTIONAL")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        read_dicom_seg(p)
    assert [type(w.message) for w in caught] == [SpacingWarning, DicomWarning, DicomWarning]
    assert {Path(w.filename).name for w in caught} == {Path(__file__).name}


# --------------------------------------------------------------------------------------
# real data
# --------------------------------------------------------------------------------------


def _need(path: Path):
    if not path.exists():
        pytest.skip(f"{path} is not present")


@pytest.mark.realdata
def test_sts001_rtstruct_counts():
    _need(STS / "rtstruct.dcm")
    rs = read_rtstruct(STS / "rtstruct.dcm")
    roi = select_roi(rs, "GTV_Mass_CT")
    assert rs.names == ["GTV_Mass_CT"]
    assert (roi.number, roi.color, roi.skipped) == (1, (255, 0, 0), {})
    assert roi.n_contours == 32 and roi.n_planes == 31
    assert sorted(len(p) for p in roi.loops) == [1] * 30 + [2]
    np.testing.assert_allclose(roi.gaps, 3.27, atol=1e-3)
    assert not roi.uneven
    assert roi.z[0] == pytest.approx(-842.08) and roi.z[-1] == pytest.approx(-743.98)


@pytest.mark.realdata
def test_sts001_contours_agree_with_mask():
    """Each plane's loops rasterised at the mask's pixel centres (even-odd) give the mask's
    slice exactly, and the resampled contours' area is the mask's within a small fraction of
    a pixel-perimeter band."""
    _need(STS / "rtstruct.dcm")
    roi = read_rtstruct(STS / "rtstruct.dcm").roi("GTV_Mass_CT")
    vol = read_volume(STS / "CT_mask.nii.gz")
    sc = roi_contours(roi)
    dz, dy, dx = vol.spacing
    np.testing.assert_allclose(vol.direction, np.eye(3))  # so frame = physical (LPS) for both
    kk = (sc.z - vol.frame_origin[2]) / dz
    np.testing.assert_allclose(kk, np.rint(kk), atol=1e-4)
    kk = np.rint(kk).astype(int)
    # the planes are exactly the mask's non-empty slices
    np.testing.assert_array_equal(kk, np.flatnonzero(vol.labels.any(axis=(1, 2))))
    yy, xx = np.mgrid[0:vol.shape[1], 0:vol.shape[2]]
    centres = vol.to_physical(np.c_[xx.ravel() * dx, yy.ravel() * dy, np.zeros(xx.size)]
                              + vol.frame_origin)[:, :2]
    worst = 0.0
    for k, loops, cs in zip(kk, roi.loops, sc.slices):
        mask = vol.labels[k].ravel().astype(bool)
        inside = np.zeros(len(centres), bool)
        for loop in loops:
            inside ^= point_in_polygon(centres, loop)
        assert np.count_nonzero(inside != mask) == 0, f"slice {k}"
        perimeter = sum(curve_length(c.points) for c in cs)
        band = perimeter * dx
        diff = abs(sum(c.area for c in cs) - mask.sum() * dx * dy)
        worst = max(worst, diff / band)
    assert worst < 0.05  # measured 0.034 (the smallest plane)


@pytest.mark.realdata
def test_liver_seg_matches_dcmqi_nrrd():
    _need(LIVER / "liver_seg.dcm")
    vol = read_dicom_seg(LIVER / "liver_seg.dcm")
    assert vol.shape == (3, 512, 512)
    assert vol.voxel_counts() == {1: 107098}
    assert vol.label_names == {1: "Liver"}
    assert vol.spacing == pytest.approx((1.0, 0.810547, 0.810547))
    ref = read_volume(LIVER / "liver_seg_dcmqi.nrrd")
    assert ref.voxel_counts() == {1: 107098}

    def labelled_physical(v):
        k, j, i = np.nonzero(v.labels)
        dz, dy, dx = v.spacing
        return v.to_physical(np.c_[i * dx, j * dy, k * dz] + v.frame_origin)

    a, b = labelled_physical(vol), labelled_physical(ref)
    # map the NRRD's labelled centres into the SEG's index grid: whole indices, same set
    dz, dy, dx = vol.spacing
    idx = (vol.to_frame(b) - vol.frame_origin) / np.array([dx, dy, dz])
    np.testing.assert_allclose(idx, np.rint(idx), atol=1e-3)
    idx = np.rint(idx).astype(int)
    assert np.all(idx >= 0) and np.all(idx < np.array(vol.shape[::-1]))
    hit = np.zeros(vol.shape, bool)
    hit[idx[:, 2], idx[:, 1], idx[:, 0]] = True
    np.testing.assert_array_equal(hit, vol.labels == 1)
    assert len(a) == len(b)


@pytest.mark.realdata
def test_real_dicom_dispatch():
    _need(LIVER / "liver_seg.dcm")
    assert is_dicom_file(LIVER / "liver_seg.dcm") and not is_dicom_file(LIVER / "liver_seg_dcmqi.nrrd")
    assert read_dicom_volume(LIVER / "liver_seg.dcm").voxel_counts() == {1: 107098}
    assert dicom_modality(LIVER / "ct" / "01.dcm") == "CT"
    with pytest.raises(InputFileError, match="^01.dcm: a CT image, not a segmentation"):
        read_dicom_volume(LIVER / "ct" / "01.dcm")
    with pytest.raises(InputFileError, match="^rtstruct.dcm: an RTSTRUCT holds contours"):
        read_dicom_volume(STS / "rtstruct.dcm")
    with pytest.raises(InputFileError, match=r"^liver_seg.dcm: not an RTSTRUCT \(Modality SEG\)"):
        read_rtstruct(LIVER / "liver_seg.dcm")


# --------------------------------------------------------------------------------------
# every other error path, by a bad edit of a good file
# --------------------------------------------------------------------------------------


def _set_frame(ds, f, group, attr, value):
    from pydicom.dataset import Dataset

    item = Dataset()
    setattr(item, attr, value)
    setattr(ds.PerFrameFunctionalGroupsSequence[f], group, [item])


def _shared(ds, group):
    return getattr(ds.SharedFunctionalGroupsSequence[0], group)[0]


SEG_EDITS = {
    "type": (lambda ds: setattr(ds, "SegmentationType", "SURFACE"),
             "Segmentation Type 'SURFACE' is not BINARY, FRACTIONAL or LABELMAP"),
    "no_pixels": (lambda ds: delattr(ds, "PixelData"), "the SEG holds no pixel data"),
    "short_pixels": (lambda ds: setattr(ds, "PixelData", b"\x00\x01"),
                     "truncated: the header promises 32 bytes of voxel data but the file "
                     "holds 2"),
    "groups": (lambda ds: ds.PerFrameFunctionalGroupsSequence.pop(),
               "1 per-frame functional groups for 2 frames"),
    "no_position": (lambda ds: delattr(ds.PerFrameFunctionalGroupsSequence[1], "PlanePositionSequence"),
                    r"frame 2 has no Image Position \(Patient\)"),
    "no_spacing": (lambda ds: delattr(_shared(ds, "PixelMeasuresSequence"), "PixelSpacing"),
                   "frame 1 has no Pixel Spacing"),
    "orient_count": (lambda ds: setattr(_shared(ds, "PlaneOrientationSequence"),
                                        "ImageOrientationPatient", [1, 0, 0, 0, 1]),
                     r"frame 1: Image Orientation \(Patient\) must be 6 finite numbers"),
    "orient_zero": (lambda ds: setattr(_shared(ds, "PlaneOrientationSequence"),
                                       "ImageOrientationPatient", [0, 0, 0, 0, 1, 0]),
                    r"Image Orientation \(Patient\) \[0.0, 0.0, 0.0, 0.0, 1.0, 0.0\] is not two unit"),
    "orient_differs": (lambda ds: _set_frame(ds, 1, "PlaneOrientationSequence",
                                             "ImageOrientationPatient", [0, 1, 0, 1, 0, 0]),
                       r"frames have different Image Orientation \(Patient\)"),
    "spacing_differs": (lambda ds: _set_frame(ds, 1, "PixelMeasuresSequence", "PixelSpacing",
                                              [0.7, 0.25]), "frames have different Pixel Spacing"),
    "spacing_zero": (lambda ds: setattr(_shared(ds, "PixelMeasuresSequence"), "PixelSpacing",
                                        [0.0, 0.25]), r"Pixel Spacing must be > 0; got \[0.0, 0.25\]"),
    "segment_zero": (lambda ds: setattr(ds.PerFrameFunctionalGroupsSequence[0]
                                        .SegmentIdentificationSequence[0],
                                        "ReferencedSegmentNumber", 0),
                     "Referenced Segment Number must be >= 1; got 0"),
    "segment_two_values": (lambda ds: setattr(ds.PerFrameFunctionalGroupsSequence[0]
                                              .SegmentIdentificationSequence[0],
                                              "ReferencedSegmentNumber", [1, 2]),
                           r"frame 1: Referenced Segment Number \[1, 2\] is not an integer"),
}


@pytest.mark.parametrize("edit", sorted(SEG_EDITS))
def test_seg_error_paths(tmp_path, edit):
    import pydicom

    a, _ = _seg_masks()
    p = make_seg(tmp_path / "e.dcm", [(1, (0, 0, 0.0), a), (1, (0, 0, 1.0), a)])
    ds = pydicom.dcmread(p)
    change, message = SEG_EDITS[edit]
    change(ds)
    ds.save_as(p, enforce_file_format=True)
    with pytest.raises((InputFileError, SpacingError), match="^e.dcm: " + message) as e:
        read_dicom_seg(p)
    assert "\n" not in str(e.value)


def test_seg_colour_pixels_refused(tmp_path):
    import pydicom

    a, _ = _seg_masks()
    p = make_seg(tmp_path / "rgb.dcm", [(1, (0, 0, 0.0), a)], seg_type="FRACTIONAL")
    ds = pydicom.dcmread(p)
    ds.SamplesPerPixel, ds.PhotometricInterpretation, ds.PlanarConfiguration = 3, "RGB", 0
    ds.NumberOfFrames = 2
    ds.PixelData = np.zeros((2, 8, 16, 3), np.uint8).tobytes()
    ds.save_as(p, enforce_file_format=True)
    with pytest.raises(InputFileError, match=r"^rgb.dcm: pixel data of shape \(2, 8, 16, 3\)"):
        read_dicom_seg(p)


RT_EDITS = {
    "no_data": (lambda c: delattr(c, "ContourData"), "has no Contour Data"),
    "nan": (lambda c: setattr(c, "ContourData", ["0", "0", "0", "1", "nan", "0", "0", "1", "0"]),
            "Contour Data holds NaN or infinite values"),
    "words": (lambda c: c.__setitem__(0x30060050, _raw_ds(b"a\\b\\c")),
              "Contour Data is not a list of numbers|malformed or truncated RTSTRUCT"),
}


def _raw_ds(value: bytes):
    from pydicom.dataelem import RawDataElement
    from pydicom.tag import Tag

    return RawDataElement(Tag(0x30060050), "DS", len(value), value, 0, False, True)


@pytest.mark.parametrize("edit", sorted(RT_EDITS))
def test_rtstruct_contour_error_paths(tmp_path, edit):
    import pydicom

    p = make_rtstruct(tmp_path / "e.dcm", [
        {"number": 1, "name": "A", "contours": [("CLOSED_PLANAR", circle(2.0, z=0.0))]}])
    ds = pydicom.dcmread(p)
    change, message = RT_EDITS[edit]
    change(ds.ROIContourSequence[0].ContourSequence[0])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds.save_as(p, enforce_file_format=True)
    with pytest.raises(InputFileError, match=f"^e.dcm: (ROI 'A': contour 1: )?({message})") as e:
        read_rtstruct(p)
    assert "\n" not in str(e.value)


def test_dicom_without_modality_or_class(tmp_path):
    from pydicom.dataset import Dataset, FileMetaDataset
    from pydicom.uid import ExplicitVRLittleEndian, generate_uid

    ds = Dataset()
    ds.file_meta = FileMetaDataset()
    ds.file_meta.TransferSyntaxUID = ExplicitVRLittleEndian
    ds.file_meta.MediaStorageSOPInstanceUID = generate_uid()
    ds.file_meta.MediaStorageSOPClassUID = RTSTRUCT_UID
    ds.PatientName = "Nobody"
    p = tmp_path / "bare.dcm"
    ds.save_as(p, enforce_file_format=True)
    with pytest.raises(InputFileError, match=r"^bare.dcm: not a DICOM file \(no Modality and no SOP Class UID\)"):
        read_rtstruct(p)


def test_unreadable_dicom(tmp_path, monkeypatch, body_rtstruct):
    import pydicom

    def denied(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(pydicom, "dcmread", denied)
    with pytest.raises(InputFileError, match="^body.dcm: permission denied$"):
        read_rtstruct(body_rtstruct)


@pytest.mark.parametrize("order", ["forward", "backward", "rolled"])
def test_oblique_contour_message_gives_one_normal_whatever_the_point_order(tmp_path, order):
    """The plane normal in the message had the sign of its largest component, which ties on
    a plane at 45 degrees, so the SVD's own sign showed through ((-0.000, 0.707, -0.707) on
    one machine, (0.000, -0.707, 0.707) on another); z first, then y, then x now decide it."""
    t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    pts = np.c_[5 * np.cos(t), 5 * np.sin(t), 5 * np.sin(t)]
    pts = {"forward": pts, "backward": pts[::-1], "rolled": np.roll(pts, 13, axis=0)}[order]
    p = make_rtstruct(tmp_path / "oblique.dcm", [
        {"number": 1, "name": "Tilted", "contours": [("CLOSED_PLANAR", pts)]}])
    with pytest.raises(InputFileError, match=r"\(plane normal \(0.000, -0.707, 0.707\), z spans"):
        read_rtstruct(p)


def test_rtstruct_rois_in_workers_same_files(tmp_path):
    """``--all-labels --workers 2`` lofts the ROIs in two processes: the same files, byte for
    byte, as one process."""
    from slicerecon.cli import app as cli

    src = make_rtstruct(tmp_path / "two.dcm", [
        {"number": 1, "name": "Big", "contours": [("CLOSED_PLANAR", circle(6.0, n=64, z=z))
                                                  for z in (0.0, 2.0, 4.0)]},
        {"number": 3, "name": "Small", "contours": [("CLOSED_PLANAR", circle(3.0, n=40, z=z,
                                                                          centre=(20.0, 0.0)))
                                                    for z in (0.0, 2.0)]}])
    for n in (1, 2):
        (tmp_path / str(n)).mkdir()
        assert cli.main([str(src), "-o", str(tmp_path / str(n) / "s.ply"), "--all-labels",
                         "--workers", str(n), "-q"]) == 0
    names = sorted(p.name for p in (tmp_path / "1").iterdir())
    assert names == ["s_1_Big.ply", "s_3_Small.ply"]
    assert names == sorted(p.name for p in (tmp_path / "2").iterdir())
    for name in names:
        assert (tmp_path / "1" / name).read_bytes() == (tmp_path / "2" / name).read_bytes()


def test_seg_segment_colours_from_recommended_display_cielab(tmp_path):
    """Recommended Display CIELab Value (L* 0-100 and a*, b* -128-127 scaled to 0-65535)
    becomes the label's sRGB colour; an item with a bad value has none."""
    import pydicom
    from skimage.color import rgb2lab

    a = np.zeros((8, 16), np.uint8)
    a[1:4, 2:6] = 1
    p = make_seg(tmp_path / "seg.dcm", [(1, (0, 0, 0.0), a), (2, (0, 0, 2.0), a),
                                        (3, (0, 0, 4.0), a)],
                 segments={1: "Liver", 2: "Kidney", 3: "Bad"}, pixel_spacing=(0.5, 0.25))
    ds = pydicom.dcmread(p)
    for item, rgb in zip(ds.SegmentSequence, ((255, 0, 0), (40, 120, 200))):
        L, A, B = rgb2lab(np.array([[rgb]], float) / 255.0)[0, 0]
        item.RecommendedDisplayCIELabValue = [round(L * 65535 / 100),
                                              round((A + 128) * 65535 / 255),
                                              round((B + 128) * 65535 / 255)]
    ds.SegmentSequence[2].RecommendedDisplayCIELabValue = [30000, 2]  # two values: none
    ds.save_as(p)
    vol = read_dicom_seg(p)
    assert set(vol.label_colors) == {1, 2}
    for lab, rgb in ((1, (255, 0, 0)), (2, (40, 120, 200))):
        assert np.abs(np.subtract(vol.label_colors[lab], rgb)).max() <= 1, lab
    # the colour reaches the surface and the scene
    from slicerecon.reconstruct import reconstruct

    assert reconstruct(vol, label=2, method="mc").info["color"] == vol.label_colors[2]


@pytest.mark.realdata
def test_liver_seg_colour_is_its_recommended_display_colour():
    _need(LIVER / "liver_seg.dcm")
    r, g, b = read_dicom_seg(LIVER / "liver_seg.dcm").label_colors[1]
    # Lab (63.6, 32.0, 30.7), a liver's red-brown
    assert r > g > b and r > 180
