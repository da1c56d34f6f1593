"""Input and output: every input format into one Volume, and the files the results go to.

The first stage of the flow (``docs/layout.md``); it imports nothing downstream of it.

* **Volumes** -- :func:`read_volume` (:mod:`.volume`) reads every label-map format (TIFF, a
  folder of TIFF or PNG slices, NIfTI, NRRD, MetaImage, ``.npy``, DICOM SEG through
  :func:`read_dicom_seg` in :mod:`.seg`) into one :class:`Volume` (:mod:`.labelmap`:
  labels ``(Z, Y, X)``, spacing ``(dz, dy, dx)`` mm, origin and direction in the file's
  physical frame), validated by the same rules whatever the format; a 3D Slicer
  ``.seg.nrrd`` through :mod:`.slicer_seg` (:func:`read_segments`: its segment table).
* **RTSTRUCT contours** -- :func:`read_rtstruct` and :func:`select_roi` (:mod:`.rtstruct`)
  read the closed planar contours of each region of interest as they are, in patient mm;
  :mod:`.dicom` holds what the two DICOM readers share.
* **Meshes and scenes** -- :func:`write_mesh` and :func:`read_mesh` (:mod:`.meshes`: PLY,
  STL, OBJ, VTP, VTK, written atomically, tagged with their frame as 3D Slicer reads it); :func:`write_scene` and :func:`read_scene`
  (:mod:`.scene`: several named, coloured label surfaces in one VTM or VTP file).
* **Curves and morph frames** -- :func:`read_curve` and :func:`write_frames`
  (:mod:`.curve_files`: CSV, TXT, NPY, SVG).

Importing this package loads numpy alone: SimpleITK, tifffile, pydicom, trimesh and
pyvista load inside the functions that need them.
"""

from .curve_files import read_curve, write_frames
from .dicom import DicomWarning, dicom_modality, is_dicom_file
from .labelmap import SpacingWarning, Volume, validate_spacing
from .meshes import MESH_FORMATS, read_mesh, write_mesh
from .rtstruct import RTStruct, Roi, read_rtstruct, rtstruct_of, select_roi
from .scene import SCENE_FORMATS, read_scene, write_scene
from .seg import read_dicom_seg, read_dicom_volume
from .slicer_seg import Segment, read_segments
from .volume import SUPPORTED_EXTENSIONS, read_volume

__all__ = [
    "read_volume", "Volume", "SpacingWarning", "validate_spacing", "SUPPORTED_EXTENSIONS",
    "read_dicom_seg", "read_dicom_volume", "is_dicom_file", "dicom_modality", "DicomWarning",
    "read_segments", "Segment",
    "read_rtstruct", "rtstruct_of", "select_roi", "RTStruct", "Roi",
    "read_mesh", "write_mesh", "MESH_FORMATS",
    "read_scene", "write_scene", "SCENE_FORMATS",
    "read_curve", "write_frames",
]
