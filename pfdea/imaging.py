"""Your own knee from MRI: label maps -> closed surfaces, articular/subchondral split, landmarks, a specimen.

A segmentation (one integer label per voxel: femur, patella, their cartilage, ...) is turned into
the data layout pfdea reads (docs/architecture.md, "Data layout"), without a hand in the loop:

* :func:`read_labels` reads NRRD (``.nrrd``/``.nhdr``), NIfTI (``.nii``/``.nii.gz``) and MetaImage
  (``.mha``/``.mhd``) through SimpleITK into a :class:`LabelImage`: the labels indexed
  ``array[i, j, k]`` along the voxel axes and the 4x4 ``affine`` from voxel index to LPS millimetres
  (ITK's, DICOM's and 3D Slicer's physical space; a NIfTI file's RAS header is converted by ITK).
  Oblique direction cosines and anisotropic spacing are part of the affine, never dropped.
* :func:`label_surfaces` makes one closed, outward-oriented surface per label (marching cubes of
  the binary mask in voxel index space, mapped through the affine, largest component, Taubin
  smoothing, optional remeshing), with a :class:`SurfaceReport` of volume and centroid agreement.
* :func:`split_by_bone` splits a cartilage solid into its articular and subchondral surfaces by
  where the cartilage label touches its bone; :func:`pfdea.thickness.cartilage_thickness` then
  gives the per-face thickness.
* :func:`patellar_landmarks` and :func:`femoral_landmarks` place the landmarks of
  ``landmarks.json`` from the bones' principal axes and the image's anatomical directions;
  :func:`check_side` checks the declared knee side against the anatomy (the fibula is lateral).
* :func:`knee_from_labels` does all of it; :func:`import_labels` writes the specimen folder
  (``pfdea import-labels``).

The bundled example is a real knee: a 3D DESS segmentation of a right knee from pymskt
(:func:`dess_knee_path`, MIT licence as pymskt declares; the scan's origin is not documented).

Examples
--------
>>> from pfdea.imaging import dess_knee_path, read_labels
>>> img = read_labels(dess_knee_path())
>>> img.array.shape, img.labels
((384, 384, 160), (1, 2, 3, 4, 5, 6, 7, 8, 9, 10))
"""
from __future__ import annotations

import gzip
import hashlib
import json
import struct
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh

from pfdea import _checks
from pfdea.errors import InputError, PfdeaWarning
from pfdea.provenance import file_sha256

__all__ = [
    "ImagingWarning", "LabelImage", "SurfaceReport", "SplitReport", "LabelKnee",
    "read_labels", "write_labels", "label_surfaces", "split_by_bone", "patellar_landmarks",
    "femoral_landmarks", "check_side", "knee_from_labels", "import_labels", "dess_knee_path",
    "anatomical_directions", "SUPPORTED_SUFFIXES", "DESS_KNEE_LABELS", "KNEE_LABEL_NAMES",
    "METRES_SPACING_MM", "DEFAULT_SMOOTH", "DEFAULT_SPLIT_TOL_MM",
]

#: File types :func:`read_labels` reads (SimpleITK's NRRD, NIfTI and MetaImage readers).
SUPPORTED_SUFFIXES = (".nrrd", ".nhdr", ".nii", ".nii.gz", ".mha", ".mhd")
#: Labels of the bundled DESS knee (pymskt's convention).
DESS_KNEE_LABELS = {"femoral_cartilage": 1, "medial_tibial_cartilage": 2, "lateral_tibial_cartilage": 3,
                    "patellar_cartilage": 4, "femur": 5, "tibia": 6, "patella": 7, "fibula": 8,
                    "lateral_meniscus": 9, "medial_meniscus": 10}
#: Names :func:`knee_from_labels` understands: the four it needs, then the optional ones.
KNEE_LABEL_NAMES = ("femur", "patella", "femoral_cartilage", "patellar_cartilage", "tibia", "fibula")
#: A voxel smaller than this (mm) is taken for a file written in metres.
METRES_SPACING_MM = 0.01
#: Taubin smoothing iterations of :func:`label_surfaces` (lambda 0.5, mu -0.53).
DEFAULT_SMOOTH = 20
#: Largest distance (mm) from a cartilage face to its bone for the face to be subchondral.
DEFAULT_SPLIT_TOL_MM = 0.5

_DESS_FILE = "SAG_3D_DESS_RIGHT_bones_cart_men_fib-label.nrrd"
_FORMATS = {".nrrd": "NRRD", ".nhdr": "NRRD", ".nii": "NIfTI", ".nii.gz": "NIfTI", ".mha": "MetaImage",
            ".mhd": "MetaImage"}
_ALIASES = {"femur_bone": "femur", "patella_bone": "patella", "femur_cartilage": "femoral_cartilage",
            "patella_cartilage": "patellar_cartilage", "tibia_bone": "tibia"}
_LPS_LETTERS = (("L", "R"), ("P", "A"), ("S", "I"))     # +x, -x / +y, -y / +z, -z in LPS
_WORDS = {"L": "left", "R": "right", "P": "posterior", "A": "anterior", "S": "superior", "I": "inferior"}


class ImagingWarning(PfdeaWarning):
    """A label map or a surface made from it may give wrong numbers (units, orientation, truncation,
    dropped pieces, a doubtful knee side); the text is also kept in the result's ``warnings``."""


def _warn(messages: list, text: str) -> None:
    messages.append(text)
    warnings.warn(text, ImagingWarning, stacklevel=3)


def dess_knee_path() -> Path:
    """The bundled real knee: a 3D DESS MRI segmentation of a right knee (NRRD, LPS, oblique).

    384 x 384 x 160 voxels of 0.365 x 0.365 x 0.70 mm; labels :data:`DESS_KNEE_LABELS`. From
    pymskt (github.com/gattia/pymskt, commit 0f56f05, MIT licence as declared in its
    pyproject.toml); the scan's origin is not documented. See ``pfdea/data/dess_knee/SOURCE.md``.

    Examples
    --------
    >>> dess_knee_path().name
    'SAG_3D_DESS_RIGHT_bones_cart_men_fib-label.nrrd'
    """
    from pfdea.datasets import data_path

    return data_path("dess_knee", _DESS_FILE)


# ------------------------------------------------------------------------------- label images
@dataclass(frozen=True)
class LabelImage:
    """A 3-D label map in LPS millimetres.

    Attributes
    ----------
    array : numpy.ndarray
        Integer labels indexed ``array[i, j, k]`` along the file's voxel axes (SimpleITK's own
        arrays are ``[k, j, i]``; :func:`read_labels` transposes them), so that voxel ``(i, j, k)``
        lies at ``affine @ [i, j, k, 1]``.
    affine : (4, 4) numpy.ndarray
        Voxel index -> LPS mm: the upper 3x3 is the direction cosines (columns) times the spacing,
        the last column the origin (the centre of voxel 0, 0, 0).
    labels : tuple of int
        The labels present, sorted, without 0 (background).
    path : pathlib.Path or None
        The file read.
    warnings : tuple of str
        :class:`ImagingWarning` texts issued on reading (units, NIfTI qform/sform).

    Examples
    --------
    >>> import numpy as np
    >>> a = np.zeros((4, 4, 4), np.uint8); a[1:3, 1:3, 1:3] = 7
    >>> img = LabelImage.from_array(a, np.diag([0.5, 0.5, 1.0, 1.0]))
    >>> img.labels, img.spacing.tolist(), img.count(7), img.voxel_volume_mm3
    ((7,), [0.5, 0.5, 1.0], 8, 0.25)
    """

    array: np.ndarray = field(repr=False)
    affine: np.ndarray
    labels: tuple
    path: Path | None = None
    warnings: tuple = ()

    @classmethod
    def from_array(cls, array, affine, path=None, warnings_=()) -> "LabelImage":
        """A checked label image from an ``[i, j, k]`` integer array and a voxel -> LPS affine."""
        where = str(path) if path is not None else "label array"
        a = _integer_labels(np.asarray(array), where)
        if a.ndim != 3:
            raise InputError(f"{where}: a label map must be 3-D, got shape {a.shape}")
        A = _check_affine(affine, where)
        return cls(array=a, affine=A, labels=_present_labels(a), path=None if path is None else Path(path),
                   warnings=tuple(warnings_))

    @property
    def shape(self) -> tuple:
        return tuple(self.array.shape)

    @property
    def spacing(self) -> np.ndarray:
        """Voxel size along i, j, k (mm)."""
        return np.linalg.norm(self.affine[:3, :3], axis=0)

    @property
    def directions(self) -> np.ndarray:
        """Unit direction of each voxel axis in LPS (columns)."""
        return self.affine[:3, :3] / self.spacing

    @property
    def voxel_volume_mm3(self) -> float:
        return float(abs(np.linalg.det(self.affine[:3, :3])))

    @property
    def name(self) -> str:
        return str(self.path) if self.path is not None else "label image"

    def to_lps(self, ijk) -> np.ndarray:
        """LPS mm of (fractional) voxel indices ``(n, 3)``."""
        ijk = np.asarray(ijk, dtype=float)
        return ijk @ self.affine[:3, :3].T + self.affine[:3, 3]

    def to_index(self, points) -> np.ndarray:
        """Fractional voxel indices of LPS points ``(n, 3)``."""
        p = np.asarray(points, dtype=float)
        return np.linalg.solve(self.affine[:3, :3], (p - self.affine[:3, 3]).T).T

    def count(self, label: int) -> int:
        """Number of voxels holding ``label``."""
        return int(np.count_nonzero(self.array == label))

    def centroid(self, label: int) -> np.ndarray:
        """LPS centroid (mm) of the voxel centres holding ``label``."""
        idx = np.nonzero(self.array == label)
        if len(idx[0]) == 0:
            raise InputError(self._absent(label))
        return self.to_lps(np.array([i.mean() for i in idx])[None])[0]

    def _absent(self, label, name=None) -> str:
        what = f"{name} (label {label})" if name else f"label {label}"
        return (f"{self.name}: {what} is absent (no voxel holds it); the labels present are "
                f"{list(self.labels) or 'none'}")


def _check_affine(affine, where) -> np.ndarray:
    A = np.asarray(affine, dtype=float)
    if A.shape != (4, 4) or not np.isfinite(A).all() or not np.allclose(A[3], [0, 0, 0, 1]):
        raise InputError(f"{where}: the affine must be a finite 4x4 matrix with last row 0 0 0 1")
    spacing = np.linalg.norm(A[:3, :3], axis=0)
    if spacing.min() <= 0 or abs(np.linalg.det(A[:3, :3])) <= 1e-12 * spacing.prod():
        raise InputError(f"{where}: the voxel axes are degenerate (zero spacing or parallel directions)")
    return A


def _integer_labels(a: np.ndarray, where: str) -> np.ndarray:
    """``a`` as non-negative integers; a probability map or negative labels are refused."""
    if a.dtype == bool:
        return a.astype(np.uint8)
    if np.issubdtype(a.dtype, np.floating):
        if not np.isfinite(a).all():
            raise InputError(f"{where}: holds NaN or infinite values; a label map holds integer labels")
        if not np.array_equal(a, np.round(a)):
            frac = float(np.mean(a != np.round(a)))
            raise InputError(f"{where}: a floating-point image whose values are not integers ({frac:.1%} of "
                             f"the voxels, range {a.min():.3g} to {a.max():.3g}): a probability map or an "
                             f"intensity image, not a label map. Threshold it into labels first")
    elif not np.issubdtype(a.dtype, np.integer):
        raise InputError(f"{where}: voxel type {a.dtype} is not a label type (integers)")
    lo, hi = (a.min(), a.max()) if a.size else (0, 0)
    if lo < 0:
        raise InputError(f"{where}: holds negative labels (down to {lo:g}); labels are 0 (background) "
                         f"and positive integers")
    if hi > np.iinfo(np.int64).max:
        raise InputError(f"{where}: labels up to {hi:g} are out of range")
    if np.issubdtype(a.dtype, np.integer):
        return a
    for t in (np.uint8, np.uint16, np.uint32, np.int64):
        if hi <= np.iinfo(t).max:
            return a.astype(t)
    return a.astype(np.int64)  # pragma: no cover


def _present_labels(a: np.ndarray) -> tuple:
    if a.size == 0:
        return ()
    if a.dtype.itemsize <= 2 or int(a.max()) < 1 << 20:
        counts = np.bincount(a.ravel())
        return tuple(int(v) for v in np.flatnonzero(counts) if v != 0)
    return tuple(int(v) for v in np.unique(a) if v != 0)


def _suffix(path: Path) -> str:
    name = path.name.lower()
    return ".nii.gz" if name.endswith(".nii.gz") else path.suffix.lower()


def _sitk():
    try:
        import SimpleITK as sitk
    except ImportError as err:  # pragma: no cover - dependency missing
        raise ImportError("pfdea.imaging needs SimpleITK (pip install simpleitk)") from err
    return sitk


def _itk_message(err: Exception) -> str:
    lines = [ln.strip() for ln in str(err).splitlines() if ln.strip()]
    useful = [ln for ln in lines if "exception" not in ln.lower() or ":" in ln]
    return (useful[-1] if useful else (lines[-1] if lines else type(err).__name__))[:300]


def read_labels(path) -> LabelImage:
    """Read a 3-D label map (NRRD, NIfTI or MetaImage) into voxel-axis order and LPS millimetres.

    SimpleITK reads all three formats and puts every image in one physical space, LPS millimetres
    (a NIfTI header's RAS qform/sform is converted by ITK, so a knee saved as NRRD and as NIfTI
    reads the same).  SimpleITK's arrays are indexed ``[k, j, i]`` (slowest axis first); the
    result is transposed to ``[i, j, k]`` so that ``array[i, j, k]`` is the voxel at
    ``affine @ [i, j, k, 1]``.  Floating-point images whose values are all integers are accepted
    as labels (saved by tools that write floats).

    Parameters
    ----------
    path : str or pathlib.Path
        ``.nrrd``, ``.nhdr``, ``.nii``, ``.nii.gz``, ``.mha`` or ``.mhd``.

    Returns
    -------
    LabelImage

    Raises
    ------
    InputError
        Naming the file: missing, unsupported suffix, unreadable, a 2-D image (one slice), a 4-D
        series or vector pixels (several values per voxel), a floating-point image that is not
        integer-valued (a probability map), negative labels.

    Warns
    -----
    ImagingWarning
        A voxel smaller than :data:`METRES_SPACING_MM` (the file is likely in metres; surfaces
        would be 1000 times too small); a NIfTI file whose qform and sform disagree (which one
        ITK used is said), or that has neither.  The texts are kept in ``LabelImage.warnings``.

    Notes
    -----
    The NIfTI qform/sform check reads the NIfTI-1 or NIfTI-2 header itself (``struct``), so
    nibabel is not needed.

    Examples
    --------
    >>> img = read_labels(dess_knee_path())
    >>> img.spacing.round(4).tolist(), round(float(img.affine[2, 3]), 3)
    ([0.3646, 0.3646, 0.7], 70.0)
    """
    path = Path(path)
    suffix = _suffix(path)
    if suffix not in SUPPORTED_SUFFIXES:
        raise InputError(f"{path}: unsupported label map type {suffix or '(no suffix)'!r}; pfdea reads NRRD "
                         f"(.nrrd, .nhdr), NIfTI (.nii, .nii.gz) and MetaImage (.mha, .mhd)")
    if not path.is_file():
        raise InputError(f"{path}: label map file not found")
    sitk = _sitk()
    try:
        img = sitk.ReadImage(str(path))
    except RuntimeError as err:
        raise InputError(f"{path}: cannot be read as {_FORMATS[suffix]} ({_itk_message(err)})") from None
    ncomp = img.GetNumberOfComponentsPerPixel()
    size = img.GetSize()
    if ncomp > 1:
        raise InputError(f"{path}: {ncomp} values per voxel (a vector, colour or multi-channel image, size "
                         f"{size}); a label map holds one integer label per voxel")
    dim = img.GetDimension()
    if dim == 2 or (dim >= 3 and sum(s > 1 for s in size[:3]) < 3):
        raise InputError(f"{path}: a 2-D image (size {size}); a label map for surfaces must be a 3-D volume")
    if dim > 4 or (dim == 4 and size[3] > 1):
        raise InputError(f"{path}: a {dim}-D image (size {size}): a series of {int(np.prod(size[3:]))} volumes; "
                         f"pass one 3-D label map")
    try:
        arr = sitk.GetArrayFromImage(img)                       # [t,] k, j, i
    except RuntimeError as err:  # pragma: no cover - pixel types SimpleITK cannot export
        raise InputError(f"{path}: cannot be read as {_FORMATS[suffix]} ({_itk_message(err)})") from None
    if dim == 4:
        arr = arr[0]
    arr = np.ascontiguousarray(arr.transpose(2, 1, 0))          # i, j, k
    D = np.asarray(img.GetDirection(), dtype=float).reshape(dim, dim)[:3, :3]
    spacing = np.asarray(img.GetSpacing(), dtype=float)[:3]
    A = np.eye(4)
    A[:3, :3] = D * spacing
    A[:3, 3] = np.asarray(img.GetOrigin(), dtype=float)[:3]
    arr = _integer_labels(arr, str(path))
    A = _check_affine(A, str(path))
    notes: list = []
    if spacing.min() < METRES_SPACING_MM:
        _warn(notes, f"{path}: voxel spacing {np.round(spacing, 6).tolist()} is below {METRES_SPACING_MM} mm: "
                     f"the file looks like it is in metres (pfdea takes image coordinates as millimetres); "
                     f"surfaces, volumes and thickness would be 1000 times too small. Rewrite it in mm")
    if _FORMATS[suffix] == "NIfTI":
        for text in _nifti_notes(path, A):
            _warn(notes, text)
    return LabelImage(array=arr, affine=A, labels=_present_labels(arr), path=path, warnings=tuple(notes))


def _nifti_raw_header(path: Path) -> bytes:
    opener = gzip.open if _suffix(path) == ".nii.gz" else open
    try:
        with opener(path, "rb") as fh:
            return fh.read(540)
    except OSError:
        return b""


def _nifti_xforms(raw: bytes) -> dict | None:
    """qform/sform codes and 4x4 RAS matrices of a NIfTI-1 or NIfTI-2 header (``None``: not one)."""
    for endian in "<>":
        if len(raw) >= 348 and struct.unpack(endian + "i", raw[:4])[0] == 348:
            pixdim = struct.unpack(endian + "8f", raw[76:108])
            qcode, scode = struct.unpack(endian + "2h", raw[252:256])
            q = struct.unpack(endian + "6f", raw[256:280])
            srow = np.array(struct.unpack(endian + "12f", raw[280:328]), dtype=float).reshape(3, 4)
            break
        if len(raw) >= 540 and struct.unpack(endian + "i", raw[:4])[0] == 540:
            pixdim = struct.unpack(endian + "8d", raw[104:168])
            qcode, scode = struct.unpack(endian + "2i", raw[344:352])
            q = struct.unpack(endian + "6d", raw[352:400])
            srow = np.array(struct.unpack(endian + "12d", raw[400:496]), dtype=float).reshape(3, 4)
            break
    else:
        return None
    b, c, d = q[:3]
    a = np.sqrt(max(0.0, 1.0 - (b * b + c * c + d * d)))
    R = np.array([[a * a + b * b - c * c - d * d, 2 * (b * c - a * d), 2 * (b * d + a * c)],
                  [2 * (b * c + a * d), a * a + c * c - b * b - d * d, 2 * (c * d - a * b)],
                  [2 * (b * d - a * c), 2 * (c * d + a * b), a * a + d * d - c * c - b * b]])
    qfac = -1.0 if pixdim[0] < 0 else 1.0
    Q = np.eye(4)
    Q[:3, :3] = R * np.array([pixdim[1], pixdim[2], pixdim[3] * qfac])
    Q[:3, 3] = q[3:]
    S = np.eye(4)
    S[:3] = srow
    return {"qform_code": int(qcode), "sform_code": int(scode), "qform": Q, "sform": S}


def _nifti_notes(path: Path, affine_lps: np.ndarray) -> list:
    """Warnings about a NIfTI header's qform and sform (their disagreement, or their absence)."""
    x = _nifti_xforms(_nifti_raw_header(path))
    if x is None:
        return []
    if x["qform_code"] <= 0 and x["sform_code"] <= 0:
        return [f"{path}: NIfTI header has neither a qform nor an sform (both codes 0): its orientation and "
                f"position are unknown; ITK placed it from the voxel size only. Check left-right and the "
                f"knee side"]
    if x["qform_code"] <= 0 or x["sform_code"] <= 0:
        return []
    ras = np.diag([-1.0, -1.0, 1.0, 1.0]) @ affine_lps          # ITK's LPS -> the header's RAS
    shape_corners = np.array([[i, j, k, 1.0] for i in (0, 1000) for j in (0, 1000) for k in (0, 1000)])
    gap = np.abs((x["qform"] - x["sform"]) @ shape_corners.T)[:3].max() / 1000.0  # mm per voxel step
    spacing = np.linalg.norm(affine_lps[:3, :3], axis=0)
    if gap <= 1e-3 * spacing.min() and np.abs(x["qform"][:3, 3] - x["sform"][:3, 3]).max() <= 1e-3:
        return []
    used = min(("qform", "sform"), key=lambda k: np.abs(x[k] - ras).max())
    diff = x["qform"][:3] - x["sform"][:3]
    axes_diff = np.abs(diff[:, :3]).max()
    how = f"origins {np.linalg.norm(diff[:, 3]):.3g} mm apart, " + (
        f"voxel axes differ by up to {axes_diff:.3g} mm per voxel" if axes_diff > 1e-4 else "voxel axes agree")
    return [f"{path}: NIfTI qform (code {x['qform_code']}) and sform (code {x['sform_code']}) disagree ({how}): "
            f"the file's space is ambiguous; ITK used the {used}. Check the surfaces' position and "
            f"orientation, or rewrite the file with one consistent transform"]


def write_labels(image: LabelImage, path) -> Path:
    """Write a :class:`LabelImage` as NRRD (``.nrrd``), NIfTI (``.nii``, ``.nii.gz``) or MetaImage (``.mha``).

    SimpleITK writes the affine's directions, spacing and origin (converted to RAS in a NIfTI
    header).  The file is written to a temporary name beside it and renamed into place; an
    existing file that pfdea did not write is never replaced (:mod:`pfdea.outputs`).

    Examples
    --------
    >>> import numpy as np, tempfile, pathlib
    >>> a = np.zeros((5, 6, 7), np.uint8); a[1:4, 2:5, 3:6] = 3
    >>> img = LabelImage.from_array(a, np.diag([0.4, 0.4, 0.8, 1]))
    >>> p = write_labels(img, pathlib.Path(tempfile.mkdtemp()) / "s.nii.gz")
    >>> back = read_labels(p)
    >>> back.array.shape, back.count(3), np.allclose(back.affine, np.diag([0.4, 0.4, 0.8, 1]))
    ((5, 6, 7), 27, True)
    """
    from pfdea.outputs import record_written, writing

    if not isinstance(image, LabelImage):
        raise InputError(f"write_labels: expected a LabelImage, got {type(image).__name__}")
    path = Path(path)
    suffix = _suffix(path)
    if suffix not in (".nrrd", ".nii", ".nii.gz", ".mha"):
        raise InputError(f"{path}: write_labels writes .nrrd, .nii, .nii.gz or .mha (one file)")
    D = image.directions
    if suffix in (".nii", ".nii.gz") and not np.allclose(D.T @ D, np.eye(3), atol=1e-6):
        raise InputError(f"{path}: NIfTI needs orthogonal voxel axes; this affine is sheared")
    sitk = _sitk()
    img = sitk.GetImageFromArray(np.ascontiguousarray(image.array.transpose(2, 1, 0)))
    img.SetSpacing([float(s) for s in image.spacing])
    img.SetDirection([float(v) for v in D.ravel()])
    img.SetOrigin([float(v) for v in image.affine[:3, 3]])
    with writing(path, keep_suffix=True) as tmp:   # refuses a file pfdea did not write; SimpleITK needs the suffix
        sitk.WriteImage(img, str(tmp), True)
    record_written(path.parent, [path])
    return path


# ------------------------------------------------------------------------------------ surfaces
@dataclass(frozen=True)
class SurfaceReport:
    """How well a label's surface holds its voxels (:func:`label_surfaces`).

    Attributes
    ----------
    name : str
    label : int
    n_voxels : int
        Voxels holding the label.
    voxel_volume_mm3 : float
        ``n_voxels`` x the voxel volume.
    mesh_volume_mm3 : float
        Volume enclosed by the returned surface.
    volume_error : float
        ``mesh_volume / voxel_volume - 1``.
    voxel_centroid, mesh_centroid : (3,) numpy.ndarray
        LPS mm: the mean of the label's voxel centres, and the surface's solid centroid.
    centroid_error_mm : float
        Their distance.
    n_dropped_components : int
        Face-connected (6-connected) pieces of the label other than the largest, left out.
    dropped_voxel_fraction : float
        Their share of the label's voxels.
    n_cavities_filled, cavity_voxels : int
        Enclosed pockets of other labels/background inside the piece, filled.
    border_faces : tuple of str
        Image faces the label touches (the surface is closed there by a flat cap: truncated by
        the field of view).
    n_faces : int
    smooth_iterations : int
    edge_mm : float or None
    seconds : float
    warnings : tuple of str
    """

    name: str
    label: int
    n_voxels: int
    voxel_volume_mm3: float
    mesh_volume_mm3: float
    volume_error: float
    voxel_centroid: np.ndarray
    mesh_centroid: np.ndarray
    centroid_error_mm: float
    n_dropped_components: int
    dropped_voxel_fraction: float
    n_cavities_filled: int
    cavity_voxels: int
    border_faces: tuple
    n_faces: int
    smooth_iterations: int
    edge_mm: float | None
    seconds: float
    warnings: tuple = ()

    def as_dict(self) -> dict:
        """JSON-friendly form."""
        out = {k: getattr(self, k) for k in self.__dataclass_fields__}
        for k in ("voxel_centroid", "mesh_centroid"):
            out[k] = [round(float(v), 4) for v in out[k]]
        out["border_faces"] = list(self.border_faces)
        out["warnings"] = list(self.warnings)
        return out


def _face_word(image: LabelImage, axis: int, high: bool) -> str:
    d = image.directions[:, axis] * (1.0 if high else -1.0)
    a = int(np.argmax(np.abs(d)))
    letter = _LPS_LETTERS[a][0 if d[a] > 0 else 1]
    n = image.shape[axis] - 1 if high else 0
    return f"{'ijk'[axis]}={n} ({_WORDS[letter]})"


def _bbox(mask: np.ndarray):
    lo, hi = [], []
    for axis in range(3):
        nz = np.flatnonzero(mask.any(axis=tuple(a for a in range(3) if a != axis)))
        lo.append(int(nz[0]))
        hi.append(int(nz[-1]) + 1)
    return np.array(lo), np.array(hi)


def _components(vertices_count: int, faces: np.ndarray) -> np.ndarray:
    """Connected component of each vertex (through the faces' edges)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    e = np.vstack([faces[:, [0, 1]], faces[:, [1, 2]]])
    g = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(vertices_count, vertices_count))
    return connected_components(g, directed=False)[1]


def _marching_cubes(image: LabelImage, keep: np.ndarray, lo: np.ndarray) -> trimesh.Trimesh:
    """Closed, outward surface (LPS mm) of a cropped binary mask (voxel index origin ``lo``)."""
    from skimage.measure import marching_cubes

    pad = np.pad(keep, 1).astype(np.float32)
    v, f, _, _ = marching_cubes(pad, 0.5, allow_degenerate=False)
    verts = image.to_lps(v.astype(np.float64) - 1.0 + lo)
    faces = f.astype(np.int64)
    if np.linalg.det(image.affine[:3, :3]) < 0:     # a mirroring affine turns the winding over
        faces = faces[:, ::-1]
    mesh = trimesh.Trimesh(verts, faces, process=False)
    if mesh.volume < 0:                                # skimage's winding convention, made certain
        mesh = trimesh.Trimesh(verts, faces[:, ::-1], process=False)
    return mesh


def _coarsen(mesh: trimesh.Trimesh, edge_mm: float, iterations: int) -> trimesh.Trimesh:
    """Near-uniform triangles of ``edge_mm``: quadric decimation (Open3D) to twice the face count of
    such a mesh when the surface is much finer, then :func:`pfdea.mesh.remesh`."""
    from pfdea.mesh import remesh

    target = int(2.0 * mesh.area / (0.433 * edge_mm * edge_mm))
    work = mesh
    if len(mesh.faces) > 1.5 * target:
        try:
            import open3d as o3d

            om = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(mesh.vertices),
                                           o3d.utility.Vector3iVector(mesh.faces.astype(np.int32)))
            dec = om.simplify_quadric_decimation(target)
            cand = trimesh.Trimesh(np.asarray(dec.vertices), np.asarray(dec.triangles), process=False)
            cand.remove_unreferenced_vertices()
            if cand.is_watertight and cand.is_winding_consistent:
                work = cand
        except ImportError:  # pragma: no cover - open3d is a dependency
            pass
    out = remesh(work, edge_mm, iterations=iterations)
    if out.volume < 0:
        out = trimesh.Trimesh(out.vertices, out.faces[:, ::-1], process=False)
    return out


def _one_surface(image: LabelImage, name: str, label: int, smooth: int, edge_mm, remesh_iterations: int):
    t0 = time.perf_counter()
    notes: list = []
    mask = image.array == label
    n_voxels = int(np.count_nonzero(mask))
    if n_voxels == 0:
        raise InputError(image._absent(label, name))
    lo, hi = _bbox(mask)
    crop = mask[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]]
    idx = np.nonzero(crop)
    voxel_centroid = image.to_lps(np.array([i.mean() for i in idx]) + lo)
    border = tuple([_face_word(image, a, False) for a in range(3) if lo[a] == 0]
                   + [_face_word(image, a, True) for a in range(3) if hi[a] == image.shape[a]])
    if border:
        _warn(notes, f"{image.name}: {name} (label {label}) touches the image border at {', '.join(border)}: it "
                     f"is truncated by the field of view, and its surface is closed there by a flat cap")
    from scipy import ndimage

    comp, n_comp = ndimage.label(crop)                     # 6-connected (face neighbours)
    sizes = np.bincount(comp.ravel())[1:]
    biggest = int(np.argmax(sizes)) + 1
    keep = comp == biggest
    dropped = n_voxels - int(sizes[biggest - 1])
    if n_comp > 1:
        _warn(notes, f"{image.name}: {name} (label {label}) has {n_comp} separate pieces; the largest is kept and "
                     f"{n_comp - 1} smaller ones ({dropped} voxels, {dropped / n_voxels:.2%} of its volume) are "
                     f"left out")
    background, n_bg = ndimage.label(~np.pad(keep, 1), structure=np.ones((3, 3, 3)))
    cavities = n_bg - 1
    cavity_voxels = 0
    if cavities > 0:
        inside = (background != background[0, 0, 0])[1:-1, 1:-1, 1:-1] & ~keep
        cavity_voxels = int(np.count_nonzero(inside))
        keep = keep | inside
        if cavity_voxels > 1e-3 * n_voxels:
            _warn(notes, f"{image.name}: {name} (label {label}) encloses {cavities} pockets of other labels "
                         f"({cavity_voxels} voxels, {cavity_voxels / n_voxels:.2%} of its volume), filled: the "
                         f"surface is the outer one")
    mesh = _marching_cubes(image, keep, lo)
    vcomp = _components(len(mesh.vertices), mesh.faces)
    if vcomp.max() > 0:      # pieces joined only along an edge or a corner of a voxel
        fcomp = vcomp[mesh.faces[:, 0]]
        big = np.argmax(np.bincount(fcomp))
        kept = np.flatnonzero(fcomp == big)
        lost = 1.0 - mesh.area_faces[kept].sum() / mesh.area
        _warn(notes, f"{image.name}: {name} (label {label}): its surface came out in {int(vcomp.max()) + 1} "
                     f"pieces (voxels or pockets touching only along a voxel edge or corner); the largest is "
                     f"kept, {lost:.2%} of the area is left out")
        used, inv = np.unique(mesh.faces[kept], return_inverse=True)
        mesh = trimesh.Trimesh(mesh.vertices[used], inv.reshape(-1, 3), process=False)
    if smooth:
        trimesh.smoothing.filter_taubin(mesh, lamb=0.5, nu=0.53, iterations=int(smooth))
        mesh = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)
    if edge_mm is not None:
        mesh = _coarsen(mesh, float(edge_mm), remesh_iterations)
    mesh.metadata["pfdea_label"] = {"name": name, "label": int(label), "source": image.name}
    voxel_volume = n_voxels * image.voxel_volume_mm3
    centroid = np.asarray(mesh.center_mass, dtype=float)
    report = SurfaceReport(
        name=name, label=int(label), n_voxels=n_voxels, voxel_volume_mm3=float(voxel_volume),
        mesh_volume_mm3=float(mesh.volume), volume_error=float(mesh.volume / voxel_volume - 1.0),
        voxel_centroid=voxel_centroid, mesh_centroid=centroid,
        centroid_error_mm=float(np.linalg.norm(centroid - voxel_centroid)), n_dropped_components=int(n_comp - 1),
        dropped_voxel_fraction=float(dropped / n_voxels), n_cavities_filled=int(cavities),
        cavity_voxels=cavity_voxels, border_faces=border, n_faces=int(len(mesh.faces)),
        smooth_iterations=int(smooth or 0), edge_mm=None if edge_mm is None else float(edge_mm),
        seconds=time.perf_counter() - t0, warnings=tuple(notes))
    return mesh, report


def _label_map(labels, image: LabelImage) -> dict:
    if not isinstance(labels, dict) or not labels:
        raise InputError(f"labels: expected a non-empty dict name -> label number, got {labels!r}")
    out = {}
    for name, value in labels.items():
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or int(value) < 1:
            raise InputError(f"labels[{name!r}]: a label number must be a positive integer, got {value!r}")
        out[str(name)] = int(value)
    absent = [f"{n} (label {v})" for n, v in out.items() if v not in image.labels]
    if absent:
        raise InputError(f"{image.name}: {', '.join(absent)} absent (no voxel holds "
                         f"{'it' if len(absent) == 1 else 'them'}); the labels present are {list(image.labels)}")
    return out


def label_surfaces(image, labels: dict, edge_mm: float | None = None, smooth: int = DEFAULT_SMOOTH,
                   return_report: bool = False, remesh_iterations: int = 5):
    """One closed, outward-oriented surface (LPS mm) per label of a label map.

    For each label: the binary mask is cropped to its bounding box and padded by one voxel (a
    label touching the image border gets closed there, and an :class:`ImagingWarning` names the
    label and the border faces: it is truncated by the field of view); its largest 6-connected
    piece is kept (the others are counted in a warning, with their share of the voxels) and
    pockets enclosed by it are filled; marching cubes (scikit-image, level 0.5) runs in voxel index
    space and the vertices are mapped through the affine, so oblique directions and anisotropic
    spacing are exact (a mirroring affine, negative determinant, has its winding turned over:
    normals point out, the volume is positive).  Then ``smooth`` iterations of Taubin smoothing
    (lambda 0.5, mu -0.53: each shrink step is undone by an inflate step, so the staircase of
    the voxels goes but the volume stays), and, with ``edge_mm``, near-uniform triangles of that
    size (quadric decimation to twice the face count, then :func:`pfdea.mesh.remesh`).

    Measured on the bundled DESS knee (0.36 x 0.36 x 0.70 mm voxels), surface volume against
    voxel volume, unsmoothed -> 20 Taubin iterations (the default): femoral cartilage -0.20 % ->
    -0.19 %, patellar cartilage -0.89 % -> -0.78 %, patella -0.06 % -> -0.03 %, femur -0.01 % ->
    -0.01 %; centroids within 0.02 mm of the voxel centroid either way.  Smoothing raises the
    per-face cartilage thickness (nearest distance from the articular surface to the bone surface,
    both made the same way) by a median of 0.06 mm (femoral) and 0.04 mm (patellar), 95th
    percentile of the change 0.16 and 0.15 mm: it takes off the staircase, whose corners sit
    nearer the other surface.  On a phantom voxelised obliquely at 0.36 x 0.36 x 0.7 mm that
    brings the thickness back toward the truth (median difference -0.09 mm unsmoothed, -0.02 mm
    smoothed; median absolute difference 0.11 and 0.07 mm; tests/test_imaging.py).  Remeshing to
    1 mm costs the thin patellar cartilage (median 1.2 mm thick) 5 % of its volume (femoral
    cartilage 1 %): use a finer ``edge_mm`` for thin cartilage.

    Parameters
    ----------
    image : LabelImage or path-like
        A label map (a path is read with :func:`read_labels`).
    labels : dict
        Surface name -> label number, e.g. ``{"femur": 5, "patella": 7, "femoral_cartilage": 1,
        "patellar_cartilage": 4}``.
    edge_mm : float, optional
        Remesh to this edge length (mm); ``None`` keeps the voxel-scale triangles.
    smooth : int
        Taubin iterations (0: the marching-cubes surface as it is).
    return_report : bool
        Also return ``{name: SurfaceReport}`` (voxel and mesh volume, voxel and mesh centroid).
    remesh_iterations : int
        Iterations of :func:`pfdea.mesh.remesh` when ``edge_mm`` is given.

    Returns
    -------
    dict of str -> trimesh.Trimesh
    dict of str -> SurfaceReport
        Only with ``return_report``.

    Raises
    ------
    InputError
        A label absent or empty (named, with the labels present); bad arguments.

    Examples
    --------
    >>> import numpy as np
    >>> i, j, k = np.mgrid[:40, :40, :20]
    >>> ball = ((i - 20) ** 2 * 0.25 + (j - 20) ** 2 * 0.25 + (k - 10) ** 2 < 64).astype(np.uint8)
    >>> img = LabelImage.from_array(ball, np.diag([0.5, 0.5, 1.0, 1.0]))
    >>> surf, rep = label_surfaces(img, {"ball": 1}, return_report=True)
    >>> surf["ball"].is_watertight, abs(rep["ball"].volume_error) < 0.02
    (True, True)
    """
    if not isinstance(image, LabelImage):
        image = read_labels(image)
    label_of = _label_map(labels, image)
    smooth = int(_checks.finite_number(smooth, "smooth", nonnegative=True))
    if edge_mm is not None:
        edge_mm = _checks.finite_number(edge_mm, "edge_mm", positive=True)
    surfaces, reports = {}, {}
    for name, label in label_of.items():
        surfaces[name], reports[name] = _one_surface(image, name, label, smooth, edge_mm, int(remesh_iterations))
    return (surfaces, reports) if return_report else surfaces


# --------------------------------------------------------------------------------------- split
@dataclass(frozen=True)
class SplitReport:
    """What :func:`split_by_bone` did.

    Attributes
    ----------
    subchondral_faces, articular_faces : numpy.ndarray
        Face indices in the (outward-oriented) cartilage solid.
    distance_mm : numpy.ndarray
        Per cartilage face: distance from its centre to the bone surface; NaN where a bound shows
        it exceeds ``tol_mm`` (the face is farther than ``tol_mm`` + the longest bone edge from
        every bone vertex) and it was not measured.
    normal_dot : numpy.ndarray
        Per cartilage face: its outward normal . the bone's outward normal at the closest point
        (NaN where not measured).
    tol_mm, max_normal_dot : float
        The rule's thresholds.
    articular_area_mm2, subchondral_area_mm2 : float
    n_islands_relabelled : int
        Faces whose label disagreed with all their neighbours, relabelled.
    warnings : tuple of str
    """

    subchondral_faces: np.ndarray = field(repr=False)
    articular_faces: np.ndarray = field(repr=False)
    distance_mm: np.ndarray = field(repr=False)
    normal_dot: np.ndarray = field(repr=False)
    tol_mm: float
    max_normal_dot: float
    articular_area_mm2: float
    subchondral_area_mm2: float
    n_islands_relabelled: int
    warnings: tuple = ()


def _subset(mesh: trimesh.Trimesh, faces: np.ndarray, role: str) -> trimesh.Trimesh:
    used, inv = np.unique(mesh.faces[faces], return_inverse=True)
    sub = trimesh.Trimesh(mesh.vertices[used], inv.reshape(-1, 3), process=False)
    sub.metadata["pfdea_parent_faces"] = np.asarray(faces, dtype=np.int64)
    sub.metadata["pfdea_role"] = role
    return sub


def split_by_bone(cartilage, bone, tol_mm: float = DEFAULT_SPLIT_TOL_MM, max_normal_dot: float = -0.5,
                  bone_label: int | None = None, return_report: bool = False):
    """Split a closed cartilage solid into articular and subchondral surfaces where it touches its bone.

    A label map says where the cartilage sits on its bone: the two labels share voxel faces there,
    and their surfaces (:func:`label_surfaces`) run together.  A face of the (outward-oriented)
    cartilage solid is **subchondral** when its centre lies within ``tol_mm`` of the bone surface
    and the two surfaces face each other there (the cartilage's outward normal . the bone's
    outward normal at the closest point < ``max_normal_dot``); every other face is **articular**
    (the joint side, the rim, and where the cartilage borders anything but its bone).  Faces
    whose side disagrees with all three edge neighbours are then given their neighbours' side.
    The articular normals point out of the cartilage, away from the bone.

    Compared with the seed's rules (App. B.1.1, :func:`pfdea.mesh.split_femoral_cartilage`: a face
    is articular when its normal points away from a sphere fitted to the whole cartilage;
    :func:`pfdea.mesh.split_patellar_cartilage`: articular when the normal's component along the
    patella -> femur axis exceeds -0.3), this rule needs no shape assumption and no axis.  On the
    bundled DESS knee (cartilage remeshed to 1 mm) the two agree closely: the sphere rule puts
    2.0 % of the femoral cartilage area on the other side (along the rim, and where trochlea and
    condyles leave the sphere), the normal rule 2.9 % of the patellar cartilage area (its rim
    walls), tests/test_imaging.py.  The label rule also holds where the seed's assumptions fail
    (a femoral cartilage far from a sphere, a patella whose axis is not known).

    Parameters
    ----------
    cartilage : trimesh.Trimesh
        Closed cartilage solid (mm), e.g. from :func:`label_surfaces`.
    bone : trimesh.Trimesh or LabelImage
        The bone surface, or the label map holding the bone (then ``bone_label`` says which label;
        its surface is made with :func:`label_surfaces`).
    tol_mm : float
        Largest face-to-bone distance of a subchondral face (default
        :data:`DEFAULT_SPLIT_TOL_MM`, about one in-plane voxel of a knee MRI; the shared faces of
        two smoothed label surfaces lie within 0.1 mm of each other).
    max_normal_dot : float
        Subchondral faces must face the bone: normal . bone normal below this (default -0.5).
    bone_label : int, optional
        With a ``LabelImage`` ``bone``.
    return_report : bool
        Also return a :class:`SplitReport`.

    Returns
    -------
    articular, subchondral : trimesh.Trimesh
        ``metadata["pfdea_parent_faces"]``: face indices in the outward-oriented cartilage solid
        (which is ``cartilage`` itself when it is already outward, as surfaces of
        :func:`label_surfaces` are).
    report : SplitReport
        Only with ``return_report``.

    Raises
    ------
    InputError
        Not a mesh, not closed, or one side empty (the cartilage does not touch that bone).

    Examples
    --------
    >>> import trimesh
    >>> bone = trimesh.creation.box(extents=(20.0, 20.0, 10.0))
    >>> cart = trimesh.creation.box(extents=(16.0, 16.0, 2.0))
    >>> _ = cart.apply_translation([0, 0, 6.0])          # sits on the bone's top face
    >>> art, sub = split_by_bone(cart, bone)
    >>> len(art.faces), len(sub.faces)                    # top and 4 sides vs bottom
    (10, 2)
    """
    from pfdea.raycast import closest_point_on_surface

    cart = _checks.mesh(cartilage, "cartilage")
    if isinstance(bone, LabelImage):
        if bone_label is None:
            raise InputError("split_by_bone: bone is a LabelImage; say which label is the bone (bone_label=)")
        bone = label_surfaces(bone, {"bone": int(bone_label)})["bone"]
    bone = _checks.mesh(bone, "bone")
    tol = _checks.finite_number(tol_mm, "tol_mm", positive=True)
    mnd = _checks.finite_number(max_normal_dot, "max_normal_dot")
    if not cart.is_watertight:
        raise InputError("split_by_bone(cartilage): the cartilage surface is not closed; split_by_bone needs the "
                         "closed solid (pfdea.imaging.label_surfaces makes one)")
    if cart.volume < 0:
        cart = trimesh.Trimesh(cart.vertices, cart.faces[:, ::-1], process=False)
    bone_normals = bone.face_normals
    if bone.is_watertight and bone.volume < 0:
        bone_normals = -bone_normals
    from scipy.spatial import cKDTree

    centres = cart.triangles_center
    # a face farther than tol from every bone vertex by more than the longest bone edge cannot lie
    # within tol of the bone surface: only the others are measured exactly
    reach = float(bone.edges_unique_length.max())
    near_vertex, _ = cKDTree(bone.vertices).query(centres)
    measured = np.flatnonzero(near_vertex - reach <= tol)
    d = np.full(len(centres), np.nan)
    dot = np.full(len(centres), np.nan)
    if len(measured):
        _, dm, tri = closest_point_on_surface(bone, centres[measured])
        d[measured] = dm
        dot[measured] = np.einsum("ij,ij->i", cart.face_normals[measured], bone_normals[tri])
    sub = np.zeros(len(centres), dtype=bool)
    sub[measured] = (d[measured] <= tol) & (dot[measured] < mnd)
    # faces whose three edge neighbours all lie on the other side take their side
    adj = cart.face_adjacency
    nb_sub = np.zeros(len(cart.faces), dtype=int)
    nb_all = np.zeros(len(cart.faces), dtype=int)
    np.add.at(nb_all, adj.ravel(), 1)
    np.add.at(nb_sub, adj[:, 0], sub[adj[:, 1]])
    np.add.at(nb_sub, adj[:, 1], sub[adj[:, 0]])
    flip = (sub & (nb_sub == 0)) | (~sub & (nb_sub == nb_all))
    sub = sub ^ flip
    s_idx, a_idx = np.flatnonzero(sub), np.flatnonzero(~sub)
    if len(s_idx) == 0 or len(a_idx) == 0:
        raise InputError(f"split_by_bone: {len(a_idx)} articular and {len(s_idx)} subchondral faces: the cartilage "
                         f"does not touch this bone within tol_mm={tol:g} mm (is it the cartilage's own bone, in "
                         f"the same frame?)")
    notes: list = []
    area = cart.area_faces
    share = area[sub].sum() / area.sum()
    if not 0.2 <= share <= 0.8:
        _warn(notes, f"split_by_bone: {share:.0%} of the cartilage area lies on the bone; a cartilage plate is "
                     f"about half on its bone: check that bone and cartilage belong together")
    art = _subset(cart, a_idx, "articular")
    subchondral = _subset(cart, s_idx, "subchondral")
    if not return_report:
        return art, subchondral
    report = SplitReport(subchondral_faces=s_idx, articular_faces=a_idx, distance_mm=d, normal_dot=dot, tol_mm=tol,
                         max_normal_dot=mnd, articular_area_mm2=float(area[~sub].sum()),
                         subchondral_area_mm2=float(area[sub].sum()), n_islands_relabelled=int(flip.sum()),
                         warnings=tuple(notes))
    return art, subchondral, report


# ----------------------------------------------------------------------------------- landmarks
def anatomical_directions(axes="LPS") -> dict:
    """Unit vectors ``right``, ``anterior``, ``superior`` (the subject's) in a frame's coordinates.

    Parameters
    ----------
    axes : str or (3, 3) array_like
        Three letters naming where each coordinate axis points, as ITK and DICOM write them:
        ``"LPS"`` (images read by :func:`read_labels`: +x to the subject's left, +y posterior,
        +z superior), ``"RAS"`` (NIfTI's world, and pfdea's MR frame of the phantom: +x right,
        +y anterior, +z superior), or any other arrangement (``"PIR"``...).  Or a rotation whose
        columns are the subject's right, anterior and superior directions.

    Examples
    --------
    >>> d = anatomical_directions("LPS")
    >>> d["right"].tolist(), d["anterior"].tolist(), d["superior"].tolist()
    ([-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0])
    """
    if isinstance(axes, str):
        code = axes.upper()
        pairs = {"R": ("right", 1.0), "L": ("right", -1.0), "A": ("anterior", 1.0), "P": ("anterior", -1.0),
                 "S": ("superior", 1.0), "I": ("superior", -1.0)}
        if len(code) != 3 or any(c not in pairs for c in code) or len({pairs[c][0] for c in code}) != 3:
            raise InputError(f"axes={axes!r}: three letters, one of R/L, A/P and S/I each (e.g. 'LPS', 'RAS')")
        out = {}
        for i, c in enumerate(code):
            v = np.zeros(3)
            v[i] = pairs[c][1]
            out[pairs[c][0]] = v
        return out
    R = np.asarray(axes, dtype=float)
    if R.shape != (3, 3) or not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise InputError("axes: a 3x3 rotation whose columns are the subject's right, anterior and superior "
                         "directions (or a code such as 'LPS')")
    return {"right": R[:, 0].copy(), "anterior": R[:, 1].copy(), "superior": R[:, 2].copy()}


def _side(side) -> str:
    if side not in ("R", "L"):
        raise InputError(f"side={side!r}: must be 'R' or 'L'")
    return side


def _lateral(dirs: dict, side: str) -> np.ndarray:
    """The lateral direction: the subject's right for a right knee, left for a left one."""
    return dirs["right"] if side == "R" else -dirs["right"]


def _weighted_axes(mesh: trimesh.Trimesh, faces=None):
    """Area-weighted centroid and principal axes (columns, increasing spread) of a surface."""
    c = mesh.triangles_center if faces is None else mesh.triangles_center[faces]
    w = mesh.area_faces if faces is None else mesh.area_faces[faces]
    m = (w[:, None] * c).sum(0) / w.sum()
    x = c - m
    cov = (w[:, None] * x).T @ x / w.sum()
    vals, vecs = np.linalg.eigh(cov)
    return m, np.sqrt(np.maximum(vals, 0)), vecs


def patellar_landmarks(patella, side: str = "R", axes="LPS", articular=None, band: float = 0.1) -> dict:
    """Superior, inferior, medial and lateral landmarks of a patella, without a hand.

    Axes: anterior-posterior is the patella's thinnest principal axis (area-weighted spread of its
    surface; its sign from the frame: posterior is ``-anterior``); superior-inferior is the frame's
    superior direction made perpendicular to it; medial-lateral completes the frame.  The two
    other principal axes are *not* used for superior-inferior: an adult patella is about as wide as
    it is tall and its outline is a rounded triangle, so they are ill-defined (the DESS patella's
    spreads are 11.2 and 10.1 mm and its principal axes lie 23 degrees from the image's; the
    knee lies straight in the scanner, so the image's superior direction is the better guide).
    Lateral is the subject's right for a right knee: in LPS (images) right is ``-x``, so for a
    right knee medial is ``+x`` (the subject's left) and lateral ``-x``; in RAS (the phantom's MR
    frame) lateral is ``+x``.

    The points lie on the articular side, as the seed picks them on the articular surface
    (App. B.1.3): on ``articular`` when it is given, else on the bone faces that face posterior
    (normal . posterior > 0.3).  Superior and inferior are the extreme points along the
    superior-inferior axis within ``band`` x the width of the ridge (the most posterior line, which
    separates the facets); medial and lateral the extremes along the medial-lateral axis within
    ``band`` x the height of the middle.  On the phantom's right patella (RAS) with its articular
    surface these fall 1.6-2.3 mm from the phantom's own landmarks (on the bone alone 3.1-6.2 mm:
    the bone lies a cartilage thickness behind), and the facet labels they give agree with those
    of the phantom's landmarks on more than 97 % of the faces (tests/test_imaging.py).

    Parameters
    ----------
    patella : trimesh.Trimesh
        Patella bone (mm).
    side : {"R", "L"}
    axes : str or (3, 3) array_like
        The frame the mesh is in (:func:`anatomical_directions`): ``"LPS"`` for surfaces from
        :func:`label_surfaces`, ``"RAS"`` for the phantom.
    articular : trimesh.Trimesh, optional
        The patellar articular surface (normals out of the cartilage), to put the points on it.
    band : float
        Half-width of the bands, as a fraction of the surface's width/height.

    Returns
    -------
    dict of str -> (3,) numpy.ndarray
        ``superior``, ``inferior``, ``medial``, ``lateral`` (the keys of ``landmarks.json``).

    Examples
    --------
    >>> from pfdea.synth.specimens import KneeShape, knee_surfaces
    >>> s = knee_surfaces(KneeShape.specimen(1), edge_mm=3.0)
    >>> lm = patellar_landmarks(s["patella_bone"], side="R", axes="RAS")
    >>> bool(lm["lateral"][0] > lm["medial"][0] and lm["superior"][2] > lm["inferior"][2])
    True
    """
    side = _side(side)
    bone = _checks.mesh(patella, "patella")
    dirs = anatomical_directions(axes)
    posterior, superior, lateral = -dirs["anterior"], dirs["superior"], _lateral(dirs, side)
    m, spread, vecs = _weighted_axes(bone)
    ap = vecs[:, 0] * np.sign(vecs[:, 0] @ posterior or 1.0)
    if ap @ posterior < np.cos(np.radians(45.0)):
        raise InputError(f"patellar_landmarks: the patella's thinnest axis lies "
                         f"{np.degrees(np.arccos(np.clip(ap @ posterior, -1, 1))):.0f} degrees from the frame's "
                         f"anterior-posterior axis; is axes={axes!r} the frame of the mesh?")
    si = superior - (superior @ ap) * ap
    si = si / np.linalg.norm(si)
    ml = np.cross(si, ap)
    ml = ml * np.sign(ml @ lateral or 1.0)
    if articular is not None:
        surf = _checks.mesh(articular, "articular")
        pts = surf.vertices
    else:
        surf = bone
        pts = bone.vertices[bone.vertex_normals @ ap > 0.3]
    if len(pts) < 10:
        raise InputError("patellar_landmarks: too few posterior-facing points; check axes= (the frame of the mesh)")
    x = pts - m
    u, v, w = x @ ml, x @ si, x @ ap
    width, height = np.ptp(u), np.ptp(v)
    mid_v = 0.5 * (v.max() + v.min())
    central = np.abs(v - mid_v) < 0.25 * height
    top = central & (w >= np.quantile(w[central], 0.95))
    u_ridge = float(np.median(u[top]))
    on_ridge = np.flatnonzero(np.abs(u - u_ridge) < band * width)
    middle = np.flatnonzero(np.abs(v - mid_v) < band * height)

    def pick(rows, along, across, centre, high):
        # the extreme along ``along`` (within 1 mm), nearest the line ``across == centre``
        a = along[rows]
        near = rows[a >= a.max() - 1.0] if high else rows[a <= a.min() + 1.0]
        return pts[near[np.argmin(np.abs(across[near] - centre))]]

    out = {"superior": pick(on_ridge, v, u, u_ridge, True), "inferior": pick(on_ridge, v, u, u_ridge, False),
           "medial": pick(middle, u, v, mid_v, False), "lateral": pick(middle, u, v, mid_v, True)}
    return {k: np.asarray(p, dtype=float).copy() for k, p in out.items()}


def _slab_centroids(mesh: trimesh.Trimesh, axis: np.ndarray, levels, half: float = 1.0, skip_caps=True):
    """Area-weighted centroid of the surface within ``half`` mm of each level along ``axis``."""
    c, a, n = mesh.triangles_center, mesh.area_faces, mesh.face_normals
    h = c @ axis
    keep = np.abs(n @ axis) < 0.9 if skip_caps else np.ones(len(c), bool)
    out = []
    for level in levels:
        s = keep & (np.abs(h - level) < half)
        if s.sum() >= 20:
            out.append((level, (a[s, None] * c[s]).sum(0) / a[s].sum()))
    return out


def _extreme_patch(points: np.ndarray, s: np.ndarray, high: bool, depth_mm: float = 2.0) -> np.ndarray:
    """The point nearest the centroid of the points within ``depth_mm`` of the extreme of ``s``."""
    near = s >= s.max() - depth_mm if high else s <= s.min() + depth_mm
    patch = points[near]
    c = patch.mean(0)
    return patch[np.argmin(np.linalg.norm(patch - c, axis=1))].copy()


def _posterior_condylar_axis(distal: np.ndarray, axis: np.ndarray, lateral: np.ndarray, posterior: np.ndarray,
                             max_deg: float = 30.0):
    """Unit lateral direction along the line tangent to both posterior condyles (perpendicular to the
    shaft), or ``None`` when it strays more than ``max_deg`` from the frame's."""
    lat0 = lateral - (lateral @ axis) * axis
    lat0 /= np.linalg.norm(lat0)
    ml = lat0
    centre = distal.mean(0)
    for _ in range(4):
        post = np.cross(axis, ml)
        post = post * np.sign(post @ posterior or 1.0)
        x = (distal - centre) @ ml
        if (x > 0).sum() < 10 or (x < 0).sum() < 10:
            return None
        p_lat = distal[x > 0][np.argmax(distal[x > 0] @ post)]
        p_med = distal[x < 0][np.argmax(distal[x < 0] @ post)]
        d = p_lat - p_med
        d = d - (d @ axis) * axis
        if np.linalg.norm(d) < 1e-6:
            return None
        ml = d / np.linalg.norm(d)
    if ml @ lat0 < np.cos(np.radians(max_deg)):
        return None
    return ml


def femoral_landmarks(femur, side: str = "R", axes="LPS", distal_mm: float = 40.0, min_shaft_mm: float = 30.0,
                      return_notes: bool = False):
    """Medial and lateral epicondyles and two points of the shaft axis of a femur, without a hand.

    The shaft axis is a line fitted through the centroids of 2 mm thick cross-sections of the
    femur's surface (its cut cap at the field of view left out), from ``distal_mm + 15`` mm above
    the distal-most point up to 3 mm below the top of what the image holds; with less than
    ``min_shaft_mm`` of shaft (a knee MRI holds a few centimetres of femur) the frame's superior
    direction is used as the shaft's direction through the sections' centroid instead, with a
    note.  The medial-lateral axis is the posterior condylar axis made perpendicular to the shaft:
    the line tangent to the backs of both condyles (found from the frame's posterior direction
    and refined four times), signed by the frame (lateral: the subject's right for a right knee;
    in LPS ``-x``); it lies within a few degrees of the transepicondylar axis and, unlike the
    distal femur's principal axes (32 degrees off on the DESS knee: the distal femur is nearly
    as deep as it is wide), is well defined.  Beyond 30 degrees from the frame's axis the frame's
    is used, with a note.  Each epicondyle is the surface point nearest the centroid of the
    distal ``distal_mm`` points within 2 mm of the extreme along that axis (the side of a condyle
    is nearly flat, so a single extreme point would wander along it); ``shaft_distal`` is the
    point of the shaft axis nearest their midpoint, ``shaft_proximal`` the point of the axis at
    the highest section.

    Parameters
    ----------
    femur : trimesh.Trimesh
        Femur bone (mm).
    side : {"R", "L"}
    axes : str or (3, 3) array_like
        The frame the mesh is in (:func:`anatomical_directions`).
    distal_mm : float
        Height of the distal femur searched for the epicondyles.
    min_shaft_mm : float
        Shortest shaft length from which its axis is fitted.
    return_notes : bool
        Also return the warnings' texts (a short shaft, no posterior condyles).

    Returns
    -------
    dict of str -> (3,) numpy.ndarray
        ``medial_epicondyle``, ``lateral_epicondyle``, ``shaft_proximal``, ``shaft_distal``.
    list of str
        Only with ``return_notes``.

    Warns
    -----
    ImagingWarning
        Too short a shaft (its direction is then the frame's superior); no posterior condyles.

    Examples
    --------
    >>> from pfdea.synth.specimens import KneeShape, knee_surfaces
    >>> s = knee_surfaces(KneeShape.specimen(1), edge_mm=3.0)
    >>> lm = femoral_landmarks(s["femur_bone"], side="R", axes="RAS")
    >>> bool(lm["lateral_epicondyle"][0] > 30 > -30 > lm["medial_epicondyle"][0])
    True
    """
    side = _side(side)
    bone = _checks.mesh(femur, "femur")
    dirs = anatomical_directions(axes)
    sup, lateral = dirs["superior"], _lateral(dirs, side)
    notes: list = []
    h = bone.vertices @ sup
    hmin, hmax = float(h.min()), float(h.max())
    lo = hmin + distal_mm + 15.0
    levels = np.arange(hmax - 3.0, lo, -2.0)
    cents = _slab_centroids(bone, sup, levels)
    if len(cents) >= 3 and cents[0][0] - cents[-1][0] >= min_shaft_mm:
        P = np.array([p for _, p in cents])
        centre = P.mean(0)
        axis = np.linalg.svd(P - centre)[2][0]
        axis = axis * np.sign(axis @ sup or 1.0)
    else:
        levels = np.arange(hmax - 3.0, hmin + distal_mm, -2.0)
        cents = _slab_centroids(bone, sup, levels) or _slab_centroids(bone, sup, [0.5 * (hmax + hmin + distal_mm)],
                                                                        half=5.0)
        if not cents:
            raise InputError("femoral_landmarks: the femur holds no cross-section above its distal part; "
                             "check axes= (the frame of the mesh) and that this is a femur")
        centre = np.array([p for _, p in cents]).mean(0)
        axis = sup.copy()
        _warn(notes, f"femoral_landmarks: the image holds {hmax - hmin:.0f} mm of femur, {max(0.0, hmax - lo):.0f} mm "
                     f"of it shaft (fewer than {min_shaft_mm:g} mm): the shaft axis is taken along the image's "
                     f"superior direction")
    distal = bone.vertices[h < hmin + distal_mm]
    ml = _posterior_condylar_axis(distal, axis, lateral, -dirs["anterior"])
    if ml is None:
        _warn(notes, "femoral_landmarks: no posterior condyles found (the line tangent to both is the "
                     "medial-lateral axis); the frame's medial-lateral axis is used")
        ml = lateral - (lateral @ axis) * axis
        ml /= np.linalg.norm(ml)
    s = distal @ ml
    lat_p = _extreme_patch(distal, s, high=True)
    med_p = _extreme_patch(distal, s, high=False)
    mid = 0.5 * (lat_p + med_p)
    shaft_distal = centre + ((mid - centre) @ axis) * axis
    top = cents[0][1]
    shaft_proximal = centre + ((top - centre) @ axis) * axis
    out = {"medial_epicondyle": med_p.copy(), "lateral_epicondyle": lat_p.copy(),
           "shaft_proximal": shaft_proximal, "shaft_distal": shaft_distal}
    return (out, notes) if return_notes else out


def check_side(image: LabelImage, labels: dict, side: str, femur=None, on_mismatch: str = "raise") -> dict:
    """Check a declared knee side against the anatomy in the image.

    The fibula lies lateral to the tibia: for a right knee toward the subject's right (LPS
    ``-x``).  With ``fibula`` and ``tibia`` labels, the offset of the fibula's voxel centroid
    from the tibia's along the subject's right decides; a contradiction beyond 5 mm raises
    (``on_mismatch="raise"``) or warns (``"warn"``).  Without them, and with a ``femur`` surface, the
    trochlea is used, a weaker cue: its lateral facet stands more anterior than its medial one,
    so the most anterior point of the distal femur's front (between 10 and 35 mm above the
    distal-most point) lies lateral of the epicondyles' midpoint; a contradiction warns only.

    Parameters
    ----------
    image : LabelImage
    labels : dict
        Names -> label numbers (``"tibia"``, ``"fibula"`` are looked for).
    side : {"R", "L"}
    femur : trimesh.Trimesh, optional
        The femur surface (LPS), for the trochlear cue.
    on_mismatch : {"raise", "warn"}

    Returns
    -------
    dict
        ``{"cue": "fibula" | "trochlea" | None, "side_found": "R" | "L" | None, "lateral_offset_mm": float,
        "warnings": [...]}``.

    Examples
    --------
    >>> img = read_labels(dess_knee_path())
    >>> r = check_side(img, DESS_KNEE_LABELS, "R")
    >>> r["cue"], r["side_found"], r["lateral_offset_mm"] > 10
    ('fibula', 'R', True)
    """
    side = _side(side)
    if on_mismatch not in ("raise", "warn"):
        raise InputError(f"on_mismatch={on_mismatch!r}: 'raise' or 'warn'")
    right = anatomical_directions("LPS")["right"]
    notes: list = []
    names = {_ALIASES.get(k, k): v for k, v in labels.items()}
    if "fibula" in names and "tibia" in names and {names["fibula"], names["tibia"]} <= set(image.labels):
        offset = float((image.centroid(names["fibula"]) - image.centroid(names["tibia"])) @ right)
        found = "R" if offset > 0 else "L"       # the fibula is lateral: to the right in a right knee
        result = {"cue": "fibula", "side_found": found, "lateral_offset_mm": offset * (1 if side == "R" else -1)}
        if found != side and abs(offset) > 5.0:
            text = (f"{image.name}: side={side!r}, but the fibula (label {names['fibula']}) lies {abs(offset):.0f} mm "
                    f"to "
                    f"the subject's {'right' if offset > 0 else 'left'} of the tibia (label {names['tibia']}) in the "
                    f"image's LPS space: the fibula is lateral, so this is a {'right' if found == 'R' else 'left'} "
                    f"knee (or the image's left-right axis is flipped). Pass side={found!r}")
            if on_mismatch == "raise":
                raise InputError(text)
            _warn(notes, text)
        result["warnings"] = notes
        return result
    if femur is None:
        return {"cue": None, "side_found": None, "lateral_offset_mm": float("nan"), "warnings": notes}
    fem = _checks.mesh(femur, "femur")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ImagingWarning)     # only the epicondyles' midpoint is used
        lm = femoral_landmarks(fem, side="R", axes="LPS")
    ant, sup = anatomical_directions("LPS")["anterior"], anatomical_directions("LPS")["superior"]
    v = fem.vertices
    h = v @ sup - (v @ sup).min()
    front = (h > 10.0) & (h < 35.0) & (fem.vertex_normals @ ant > 0.5)
    if front.sum() < 20:
        return {"cue": None, "side_found": None, "lateral_offset_mm": float("nan"), "warnings": notes}
    mid = 0.5 * (lm["medial_epicondyle"] + lm["lateral_epicondyle"])
    pts = v[front]
    x = (pts - mid) @ right
    y = pts @ ant
    r_front, l_front = (y[x > 5].max() if (x > 5).any() else -np.inf), (y[x < -5].max() if (x < -5).any() else -np.inf)
    found = "R" if r_front > l_front else "L"    # the lateral facet stands more anterior
    diff = float(abs(r_front - l_front))
    result = {"cue": "trochlea", "side_found": found, "lateral_offset_mm": diff if found == side else -diff,
              "warnings": notes}
    if found != side and diff > 1.5:
        _warn(notes, f"{image.name}: side={side!r}, but the trochlea's more anterior facet is on the subject's "
                     f"{'right' if found == 'R' else 'left'} ({diff:.1f} mm), as in a "
                     f"{'right' if found == 'R' else 'left'} knee; check the side (a fibula label would settle it)")
    return result


# ------------------------------------------------------------------------------------- import
@dataclass
class LabelKnee:
    """A knee made from a label map by :func:`knee_from_labels` (LPS mm).

    Attributes
    ----------
    source : Path or None
        The label map file (``None`` for a label image built in memory).
    sha256 : str
        Of the source file (of the array and affine for an in-memory image).
    side : str
    labels : dict
        Name -> label number used.
    surfaces : dict of str -> trimesh.Trimesh
        Closed surfaces (``femur``, ``patella``, ``femoral_cartilage``, ``patellar_cartilage``,
        optionally ``tibia``).
    reports : dict of str -> SurfaceReport
    articular, subchondral : dict of str -> trimesh.Trimesh
        Per cartilage (``"femur"``, ``"patella"``): the label split (:func:`split_by_bone`).
    thickness : dict of str -> numpy.ndarray
        Per-face thickness of the articular surfaces (:func:`pfdea.thickness.cartilage_thickness`).
    landmarks : dict
        ``{"femur": {...}, "patella": {...}}`` (automatic).
    settings : dict
    side_check : dict
    seconds : dict
        Wall time of each step.
    warnings : list of str
    """

    source: Path
    sha256: str
    side: str
    labels: dict
    surfaces: dict
    reports: dict
    articular: dict
    subchondral: dict
    thickness: dict
    landmarks: dict
    settings: dict
    side_check: dict
    seconds: dict
    warnings: list


def _knee_labels(labels) -> dict:
    if not isinstance(labels, dict):
        raise InputError(f"labels: expected a dict name -> label number, got {labels!r}")
    out = {_ALIASES.get(str(k), str(k)): v for k, v in labels.items()}
    missing = [k for k in KNEE_LABEL_NAMES[:4] if k not in out]
    if missing:
        raise InputError(f"labels: missing {missing}; a knee needs {list(KNEE_LABEL_NAMES[:4])} "
                         f"(and may give 'tibia', 'fibula')")
    unknown = [k for k in out if k not in KNEE_LABEL_NAMES]
    if unknown:
        raise InputError(f"labels: unknown names {unknown}; use {list(KNEE_LABEL_NAMES)}")
    return out


def knee_from_labels(seg_path, labels: dict, side: str, edge_mm: float | None = 1.0, smooth: int = DEFAULT_SMOOTH,
                     split_tol_mm: float = DEFAULT_SPLIT_TOL_MM, side_check: str = "raise") -> LabelKnee:
    """Read a label map and make the knee: surfaces, label split, thickness, landmarks, side check.

    Steps: :func:`read_labels`; :func:`check_side`; :func:`label_surfaces` (bones at the voxel
    scale, cartilage remeshed to ``edge_mm``, as :meth:`pfdea.model.JointModel.from_directory`
    remeshes only the cartilage); :func:`split_by_bone` of each cartilage on its bone;
    :func:`pfdea.thickness.cartilage_thickness` (nearest) of each articular surface on its bone;
    :func:`patellar_landmarks` (on the patellar articular surface) and :func:`femoral_landmarks`.
    The warnings of every step are collected in ``warnings``.

    Parameters
    ----------
    seg_path : path-like or LabelImage
        The label map (a file, or one already read or built in memory).
    labels : dict
        ``femur``, ``patella``, ``femoral_cartilage``, ``patellar_cartilage`` -> label numbers;
        optionally ``tibia`` (written too) and ``fibula`` (side check).  The layout's names
        (``femur_bone``, ``patella_cartilage``...) are accepted.
    side : {"R", "L"}
    edge_mm : float or None
        Cartilage edge length; ``None`` keeps voxel-scale triangles.
    smooth : int
        Taubin iterations (:func:`label_surfaces`).
    split_tol_mm : float
        :func:`split_by_bone`'s ``tol_mm``.
    side_check : {"raise", "warn", "off"}

    Returns
    -------
    LabelKnee

    Examples
    --------
    The bundled knee at half its in-plane resolution (quick):

    >>> import numpy as np, warnings
    >>> img = read_labels(dess_knee_path())
    >>> half = LabelImage.from_array(img.array[::2, ::2], img.affine @ np.diag([2, 2, 1, 1]))
    >>> with warnings.catch_warnings():
    ...     warnings.simplefilter("ignore", ImagingWarning)    # femur and tibia cut by the field of view
    ...     knee = knee_from_labels(half, {"femur": 5, "patella": 7, "femoral_cartilage": 1,
    ...                             "patellar_cartilage": 4, "tibia": 6, "fibula": 8}, side="R", edge_mm=None)
    >>> sorted(knee.landmarks), knee.side_check["side_found"], 1.0 < float(np.median(knee.thickness["patella"])) < 1.5
    (['femur', 'patella'], 'R', True)
    """
    from pfdea.thickness import cartilage_thickness

    side = _side(side)
    names = _knee_labels(labels)
    if side_check not in ("raise", "warn", "off"):
        raise InputError(f"side_check={side_check!r}: 'raise', 'warn' or 'off'")
    seconds = {}
    t = time.perf_counter()
    if isinstance(seg_path, LabelImage):
        image = seg_path
        seg_path = image.path
        sha = file_sha256(seg_path) if seg_path is not None and image.path.is_file() else hashlib.sha256(
            np.ascontiguousarray(image.array).tobytes() + image.affine.tobytes()).hexdigest()
    else:
        seg_path = Path(seg_path)
        image = read_labels(seg_path)
        sha = file_sha256(seg_path)
    _label_map(names, image)                 # every label named must be present
    seconds["read"] = time.perf_counter() - t
    notes = list(image.warnings)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        t = time.perf_counter()
        checked = {"cue": None, "side_found": None, "lateral_offset_mm": float("nan"), "warnings": []}
        if side_check != "off":
            checked = check_side(image, names, side, on_mismatch=side_check)
        bones = {k: names[k] for k in ("femur", "patella", "tibia") if k in names}
        carts = {k: names[k] for k in ("femoral_cartilage", "patellar_cartilage")}
        surfaces, reports = label_surfaces(image, bones, smooth=smooth, return_report=True)
        s2, r2 = label_surfaces(image, carts, edge_mm=edge_mm, smooth=smooth, return_report=True)
        surfaces.update(s2)
        reports.update(r2)
        seconds["surfaces"] = time.perf_counter() - t
        t = time.perf_counter()
        articular, subchondral, thickness = {}, {}, {}
        for body, cart in (("femur", "femoral_cartilage"), ("patella", "patellar_cartilage")):
            articular[body], subchondral[body] = split_by_bone(surfaces[cart], surfaces[body], tol_mm=split_tol_mm)
        seconds["split"] = time.perf_counter() - t
        t = time.perf_counter()
        for body in ("femur", "patella"):
            thickness[body] = cartilage_thickness(articular[body], surfaces[body], name=f"{body} cartilage")
        seconds["thickness"] = time.perf_counter() - t
        t = time.perf_counter()
        fem_lm = femoral_landmarks(surfaces["femur"], side=side, axes="LPS")
        pat_lm = patellar_landmarks(surfaces["patella"], side=side, axes="LPS", articular=articular["patella"])
        seconds["landmarks"] = time.perf_counter() - t
        if side_check != "off" and checked["cue"] is None:
            checked = check_side(image, names, side, femur=surfaces["femur"], on_mismatch=side_check)
    for w in caught:
        if issubclass(w.category, PfdeaWarning):
            notes.append(str(w.message))
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    settings = {"edge_mm": edge_mm, "bone_edge_mm": None, "smooth_taubin_iterations": smooth,
                "split": {"rule": "pfdea.imaging.split_by_bone", "tol_mm": split_tol_mm, "max_normal_dot": -0.5},
                "thickness": "pfdea.thickness.cartilage_thickness(method='nearest')",
                "frame": "LPS millimetres (the image's physical space)"}
    return LabelKnee(source=seg_path, sha256=sha, side=side, labels=dict(names), surfaces=surfaces, reports=reports,
                     articular=articular, subchondral=subchondral, thickness=thickness,
                     landmarks={"femur": fem_lm, "patella": pat_lm}, settings=settings, side_check=checked,
                     seconds=seconds, warnings=list(dict.fromkeys(notes)))


_FILES = {"femur": "femur_bone", "patella": "patella_bone", "femoral_cartilage": "femur_cartilage",
          "patellar_cartilage": "patella_cartilage", "tibia": "tibia_bone"}


def import_labels(seg_path, labels: dict, side: str, out_dir, edge_mm: float | None = 1.0,
                  smooth: int = DEFAULT_SMOOTH, split_tol_mm: float = DEFAULT_SPLIT_TOL_MM,
                  side_check: str = "raise", return_knee: bool = False):
    """Import a knee segmentation as a specimen folder of the data layout (``pfdea import-labels``).

    Writes ``femur_bone.stl``, ``femur_cartilage.stl``, ``patella_bone.stl``,
    ``patella_cartilage.stl`` (closed solids; ``tibia_bone.stl`` with a ``tibia`` label),
    ``landmarks.json`` (automatic: :func:`femoral_landmarks`, :func:`patellar_landmarks`) and
    ``specimen.json`` (side; the source file and its SHA-256; labels; settings; ``"landmarks":
    "automatic"``; the surfaces' volume and centroid checks; the thickness summary; every warning),
    in LPS millimetres.  ``specimen.json`` says ``"cartilage_split": "bone"``: the import split
    each cartilage where it touches its bone (:func:`split_by_bone`);
    :meth:`~pfdea.model.JointModel.from_directory` reads that and splits the closed solids the same
    way (the seed's rules agree with it on 97-98 % of the DESS cartilage area).  ``blocks_mr.csv``
    (registration cubes) is optional in the layout and not written.  The files are
    written together (:func:`pfdea.outputs.replace_together`) and recorded as pfdea's; a file in
    ``out_dir`` that pfdea did not write is never replaced.

    Parameters
    ----------
    seg_path : path-like or LabelImage
        See :func:`knee_from_labels`.
    labels : dict
        See :func:`knee_from_labels`.
    side : {"R", "L"}
    out_dir : path-like
        The specimen folder (created).
    edge_mm, smooth, split_tol_mm, side_check
        See :func:`knee_from_labels`.
    return_knee : bool
        Also return the :class:`LabelKnee`.

    Returns
    -------
    pathlib.Path
        ``out_dir``.
    LabelKnee
        Only with ``return_knee``.

    Examples
    --------
    The bundled knee at half its in-plane resolution (quick; :func:`knee_from_labels`); read it
    back with ``pfdea.model.JointModel.from_directory(out)``:

    >>> import numpy as np, tempfile, pathlib, warnings
    >>> img = read_labels(dess_knee_path())
    >>> half = LabelImage.from_array(img.array[::2, ::2], img.affine @ np.diag([2, 2, 1, 1]))
    >>> with warnings.catch_warnings():
    ...     warnings.simplefilter("ignore", ImagingWarning)    # femur cut by the field of view
    ...     out = import_labels(half, {"femur": 5, "patella": 7, "femoral_cartilage": 1, "patellar_cartilage": 4},
    ...                         "R", pathlib.Path(tempfile.mkdtemp()) / "dess", edge_mm=None, side_check="off")
    >>> sorted(p.name for p in out.iterdir() if not p.name.startswith("."))   # doctest: +NORMALIZE_WHITESPACE
    ['femur_bone.stl', 'femur_cartilage.stl', 'landmarks.json', 'patella_bone.stl',
     'patella_cartilage.stl', 'specimen.json']
    """
    from pfdea import __version__
    from pfdea.outputs import record_written, replace_together

    knee = knee_from_labels(seg_path, labels, side, edge_mm=edge_mm, smooth=smooth, split_tol_mm=split_tol_mm,
                            side_check=side_check)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    contents = {}
    for name, mesh in knee.surfaces.items():
        contents[out / f"{_FILES[name]}.stl"] = mesh.export(file_type="stl")
    lm = {body: {k: [round(float(x), 4) for x in p] for k, p in pts.items()} for body, pts in knee.landmarks.items()}
    contents[out / "landmarks.json"] = json.dumps(lm, indent=1, sort_keys=True) + "\n"
    thick = {body: {"mean_mm": round(float(t.mean()), 4), "median_mm": round(float(np.median(t)), 4),
                    "max_mm": round(float(t.max()), 4), "n_faces": int(len(t))} for body, t in knee.thickness.items()}
    info = {
        "id": out.name, "side": knee.side, "landmarks": "automatic", "cartilage_split": "bone",
        "source": ({"file": knee.source.name, "path": str(knee.source), "sha256": knee.sha256,
                    "format": _FORMATS.get(_suffix(knee.source), "unknown")} if knee.source is not None else
                   {"file": None, "path": None, "sha256": knee.sha256,
                    "format": "in-memory LabelImage (sha256 of its array and affine)"}),
        "labels": knee.labels, "settings": knee.settings, "frame": "LPS mm (image physical space)",
        "side_check": {k: v for k, v in knee.side_check.items() if k != "warnings"},
        "surfaces": {name: r.as_dict() for name, r in knee.reports.items()},
        "thickness": thick, "warnings": knee.warnings, "pfdea_version": __version__,
        "notes": "imported from a label map by pfdea.imaging.import_labels; landmarks placed automatically",
    }
    contents[out / "specimen.json"] = json.dumps(info, indent=1, sort_keys=True, default=_json_default) + "\n"
    written = replace_together(contents)
    record_written(out, written)
    return (out, knee) if return_knee else out


def _json_default(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")
