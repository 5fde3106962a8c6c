"""Figures of a knee made from a label map (notebook 08): slices with the surfaces' contours, and
cartilage thickness maps in LPS millimetres (:mod:`pfdea.imaging`)."""
from __future__ import annotations

import numpy as np
import trimesh

from pfdea.viz import style
from pfdea.viz.plots import face_map

__all__ = ["slice_plane", "slice_contours", "slices_figure", "thickness_maps_figure"]

#: Colours of the label contours, by surface name.
CONTOUR_COLOURS = {"femur": "#1f77b4", "patella": "#2ca02c", "femoral_cartilage": "#ff7f0e",
                   "patellar_cartilage": "#d62728", "tibia": "#9467bd"}


def slice_plane(image, k: int) -> tuple[np.ndarray, np.ndarray]:
    """``(origin, normal)`` in LPS mm of the plane through the voxel centres of slice ``k`` (third
    voxel axis): it holds the first two voxel axes, oblique or not.

    Examples
    --------
    >>> import numpy as np
    >>> from pfdea.imaging import LabelImage
    >>> img = LabelImage.from_array(np.zeros((4, 4, 4), np.uint8), np.diag([0.5, 0.5, 2.0, 1.0]))
    >>> [v.tolist() for v in slice_plane(img, 3)]
    [[0.0, 0.0, 6.0], [0.0, 0.0, 1.0]]
    """
    A = np.asarray(image.affine, float)
    origin = A[:3, :3] @ np.array([0.0, 0.0, float(k)]) + A[:3, 3]
    normal = np.cross(A[:3, 0], A[:3, 1])
    return origin, normal / np.linalg.norm(normal)


def slice_contours(mesh: trimesh.Trimesh, image, k: int) -> list[np.ndarray]:
    """The closed surface's cross-section with slice ``k``, as polylines in voxel index (i, j)."""
    origin, normal = slice_plane(image, k)
    lines = trimesh.intersections.mesh_plane(mesh, normal, origin)        # (n, 2, 3) segments, LPS mm
    if len(lines) == 0:
        return []
    ij = image.to_index(lines.reshape(-1, 3))[:, :2].reshape(-1, 2, 2)
    return [seg for seg in ij]


def slices_figure(image, surfaces: dict, slices, title: str = ""):
    """Label-map slices (third voxel axis) with each surface's cross-section drawn over them.

    Parameters
    ----------
    image : pfdea.imaging.LabelImage
    surfaces : dict of name -> trimesh.Trimesh
        Closed surfaces in LPS mm (:func:`pfdea.imaging.label_surfaces`).
    slices : sequence of int
        Slice indices ``k``.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    fig, axes = plt.subplots(1, len(slices), figsize=(4.6 * len(slices), 5.0), layout="constrained", squeeze=False)
    present = [int(v) for v in image.labels]
    for ax, k in zip(axes[0], slices):
        plane = np.asarray(image.array[:, :, int(k)]).T          # rows j, columns i
        shown = np.ma.masked_equal(plane, 0)
        ax.imshow(shown, cmap="tab10", vmin=0.5, vmax=max(present + [10]) + 0.5, interpolation="nearest",
                  origin="upper", alpha=0.45)
        for name, mesh in surfaces.items():
            segments = slice_contours(mesh, image, int(k))
            if segments:
                ax.add_collection(LineCollection(segments, colors=CONTOUR_COLOURS.get(name, "k"), linewidths=0.9))
        ax.set_title(f"slice k = {int(k)}", fontsize=10)
        ax.set_xlabel("voxel i (first voxel axis)")
        ax.set_ylabel("voxel j (second voxel axis)")
        ax.set_aspect(float(image.spacing[1] / image.spacing[0]))
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color=CONTOUR_COLOURS.get(name, "k"), label=name.replace("_", " ")) for name in surfaces]
    axes[0][0].legend(handles=handles, loc="lower left", fontsize=8, framealpha=0.8)
    if title:
        fig.suptitle(title, fontsize=11)
    return fig


def _lps_front_view(points: np.ndarray, side: str) -> np.ndarray:
    """LPS points seen from the front: x to the subject's lateral side, y superior (mm)."""
    lateral = -1.0 if side == "R" else 1.0                 # LPS +x is the subject's left
    return np.c_[lateral * points[:, 0], points[:, 2], -points[:, 1]]


def thickness_maps_figure(patella, h_patella, frame_patella, femur, h_femur, labels, side: str = "R",
                          vmax=None, min_anterior: float = 0.5):
    """Patellar and trochlear cartilage thickness maps and the patellar facets (3 panels).

    Parameters
    ----------
    patella, femur : trimesh.Trimesh
        Articular surfaces, LPS mm.
    h_patella, h_femur : (n,) arrays
        Per-face thickness (mm).
    frame_patella : (4, 4) array
        The patellar facet frame ``T_world_patella`` (:func:`pfdea.facets.patellar_frame`): the
        patellar maps are drawn in it (x lateral, z superior).
    labels : (n_patella,) array of "medial"/"lateral"
    side : {"R", "L"}
    vmax : float, optional
        Top of the colour scale (mm); default the 99th percentile of both.
    min_anterior : float
        Femoral faces whose normal points anterior by at least this cosine make the trochlear map.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt

    vmax = float(max(np.percentile(h_patella, 99), np.percentile(h_femur, 99))) if vmax is None else float(vmax)
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.8), gridspec_kw={"width_ratios": [1, 1.4, 1]}, layout="constrained")
    to_patella = np.linalg.inv(np.asarray(frame_patella, float))
    face_map(axes[0], patella, h_patella, T_frame_world=to_patella, axes=(0, 2), vmin=0, vmax=vmax,
             label="thickness (mm)")
    axes[0].set_title("A) patellar cartilage thickness\n(in the patellar facet frame: x lateral, z superior)", fontsize=10)
    front = -np.asarray(femur.face_normals)[:, 1] >= min_anterior          # LPS: anterior is -y
    trochlea = femur.submesh([np.flatnonzero(front)], append=True)
    view = trimesh.Trimesh(_lps_front_view(np.asarray(trochlea.vertices), side), trochlea.faces, process=False)
    face_map(axes[1], view, np.asarray(h_femur)[front], axes=(0, 1), vmin=0, vmax=vmax, label="thickness (mm)")
    axes[1].set_title(f"B) femoral cartilage thickness, anterior-facing faces (trochlea; cos >= {min_anterior:g})\n"
                      "(seen from the front: x lateral, y superior)", fontsize=10)
    code = (np.asarray(labels) == "lateral").astype(float)
    face_map(axes[2], patella, code, T_frame_world=to_patella, axes=(0, 2), cmap="coolwarm", vmin=-0.5, vmax=1.5,
             colorbar=False)
    axes[2].set_title("C) patellar facets: lateral (red), medial (blue)", fontsize=10)
    for ax in axes:
        ax.set_xlabel("medial  <-  x (mm)  ->  lateral")
        ax.set_ylabel("superior (mm)")
    return fig
