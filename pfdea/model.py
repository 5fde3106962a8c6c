"""The joint model: femur and patella (bone, articular cartilage with thickness, facet labels,
landmarks) read from a specimen directory of the data layout (docs/architecture.md), and the experiment inputs
of a position (digitised registration cubes, pressure film) turned into posed bodies.

A specimen directory (``data/raw/specimens/<id>/``, the phantom writes the same)::

    specimen.json  femur_bone.stl femur_cartilage.stl patella_bone.stl patella_cartilage.stl
    [tibia_bone.stl]  landmarks.json  blocks_mr.csv  positions/<pos>/trial_<k>/{digitizer,pressure}.csv
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import trimesh

from pfdea.errors import InputError
from pfdea.layout import read_points

__all__ = ["Body", "JointModel", "load_position", "read_points", "block_frames", "posed_bodies",
           "MESH_FILES"]

MESH_FILES = ("femur_bone", "femur_cartilage", "patella_bone", "patella_cartilage")
LANDMARK_KEYS = {"femur": ("medial_epicondyle", "lateral_epicondyle", "shaft_proximal", "shaft_distal"),
                 "patella": ("superior", "inferior", "medial", "lateral")}


@dataclass
class Body:
    """One bone with its articular cartilage.

    Attributes
    ----------
    name : str
    bone : trimesh.Trimesh
    cartilage_mesh : trimesh.Trimesh or None
        The closed cartilage solid as segmented.
    cartilage : pfdea.contact.Cartilage or None
        Articular surface (normals out of the cartilage) + per-face thickness (mm).
    subchondral : trimesh.Trimesh or None
        The bone-side faces of the cartilage solid.
    landmarks : dict of str -> (3,) ndarray
    facet_labels : ndarray of str or None
        "medial"/"lateral" per articular face (patella only).
    frame : (4, 4) ndarray or None
        Patellar facet frame (seed App. B.1.3), patella only.
    """
    name: str
    bone: trimesh.Trimesh
    cartilage_mesh: trimesh.Trimesh | None = None
    cartilage: object = None
    subchondral: trimesh.Trimesh | None = None
    landmarks: dict = field(default_factory=dict)
    facet_labels: np.ndarray | None = None
    frame: np.ndarray | None = None

    @property
    def articular(self) -> trimesh.Trimesh | None:
        return None if self.cartilage is None else self.cartilage.surface


def _landmark_dict(raw, where):
    out = {}
    for body, points in raw.items():
        if not isinstance(points, dict):
            raise InputError(f"{where}: landmarks of {body!r} must be a mapping name -> [x, y, z]")
        out[body] = {}
        for k, v in points.items():
            p = np.asarray(v, dtype=float)
            if p.shape != (3,) or not np.isfinite(p).all():
                raise InputError(f"{where}: landmark {body}.{k} must be three finite numbers, got {v!r}")
            out[body][k] = p
    for body, keys in LANDMARK_KEYS.items():
        missing = [k for k in keys if k not in out.get(body, {})]
        if missing:
            raise InputError(f"{where}: missing {body} landmarks {missing}")
    return out


@dataclass
class JointModel:
    """A patellofemoral joint ready for contact analysis (see module docstring).

    Examples
    --------
    >>> from pfdea.synth.specimens import specimen
    >>> m = specimen(1, edge_mm=2.0)
    >>> sorted(set(m.patella.facet_labels.tolist()))
    ['lateral', 'medial']
    """
    femur: Body
    patella: Body
    side: str = "R"
    tibia: Body | None = None
    name: str = ""
    info: dict = field(default_factory=dict)
    meshes: dict = field(default_factory=dict)
    blocks_mr: pd.DataFrame | None = None
    experiments: dict = field(default_factory=dict)
    shape: object = None
    path: Path | None = None
    film: object = None
    #: Warnings of the model's building (implausible thickness maps: pfdea.thickness), also issued.
    warnings: tuple = ()

    @property
    def landmarks(self) -> dict:
        out = {"femur": self.femur.landmarks, "patella": self.patella.landmarks}
        if self.tibia is not None and self.tibia.landmarks:
            out["tibia"] = self.tibia.landmarks
        return out

    @classmethod
    def from_meshes(cls, meshes: dict, landmarks: dict, side: str = "R", name: str = "",
                    info: dict | None = None, thickness_method: str = "nearest") -> "JointModel":
        """Build a model from in-memory meshes (keys of :data:`MESH_FILES`, optional
        ``tibia_bone``) and landmarks ({body: {name: (3,)}}, keys of pfdea.frames).

        Splits each cartilage into articular and subchondral faces (pfdea.mesh), computes the
        per-face thickness against the bone (pfdea.thickness), the patellar facet frame and labels
        (pfdea.facets).
        """
        from pfdea.contact import Cartilage
        from pfdea.facets import label_facets, patellar_frame
        from pfdea.thickness import cartilage_thickness
        from pfdea.mesh import split_femoral_cartilage, split_patellar_cartilage

        if side not in ("R", "L"):
            raise InputError(f"JointModel: side must be 'R' or 'L', got {side!r}")
        missing = [k for k in MESH_FILES if k not in meshes]
        if missing:
            raise InputError(f"JointModel{(' ' + name) if name else ''}: missing meshes {missing}")
        lm = _landmark_dict(landmarks, f"JointModel {name} landmarks")
        pl = lm["patella"]
        frame = patellar_frame(pl["superior"], pl["inferior"], pl["medial"], pl["lateral"], side=side)
        # the articular surface faces the femur: posterior of the patella = from bone to cartilage
        posterior = meshes["patella_cartilage"].center_mass - meshes["patella_bone"].center_mass
        posterior /= np.linalg.norm(posterior)
        if (info or {}).get("cartilage_split") == "bone":
            # imported from a label map (pfdea.imaging.import_labels): the side that touches the bone
            from pfdea.imaging import split_by_bone

            p_art, p_sub = split_by_bone(meshes["patella_cartilage"], meshes["patella_bone"])
            f_art, f_sub = split_by_bone(meshes["femur_cartilage"], meshes["femur_bone"])
        else:
            p_art, p_sub = split_patellar_cartilage(meshes["patella_cartilage"], posterior)
            f_art, f_sub = split_femoral_cartilage(meshes["femur_cartilage"])
        p_t, p_rep = cartilage_thickness(p_art, meshes["patella_bone"], method=thickness_method, return_report=True,
                                         name=f"{name} patella".strip())
        f_t, f_rep = cartilage_thickness(f_art, meshes["femur_bone"], method=thickness_method, return_report=True,
                                         name=f"{name} femur".strip())
        patella = Body("patella", meshes["patella_bone"], meshes["patella_cartilage"],
                       Cartilage(p_art, p_t, name="patella"), p_sub, pl, None, frame)
        patella.facet_labels = np.asarray(label_facets(p_art, frame, side=side))
        femur = Body("femur", meshes["femur_bone"], meshes["femur_cartilage"],
                     Cartilage(f_art, f_t, name="femur"), f_sub, lm["femur"])
        tibia = None
        if "tibia_bone" in meshes or "tibia" in lm:
            tibia = Body("tibia", meshes.get("tibia_bone"), landmarks=lm.get("tibia", {}))
        film = None
        if isinstance((info or {}).get("film"), dict):
            from pfdea.layout import FilmPlacement
            film = FilmPlacement.from_dict(info["film"], f"{name or 'JointModel'} specimen.json")
        return cls(femur=femur, patella=patella, side=side, tibia=tibia, name=name, info=dict(info or {}),
                   meshes=dict(meshes), film=film, warnings=p_rep.warnings + f_rep.warnings)

    @classmethod
    def from_directory(cls, path, edge_mm: float | None = None) -> "JointModel":
        """Read a specimen directory of the data layout (:func:`pfdea.layout.read_specimen`).

        Parameters
        ----------
        path : str or Path
            The specimen folder (holding specimen.json and the STL/PLY/OBJ files).
        edge_mm : float, optional
            Remesh the cartilage to this edge (pfdea.mesh.remesh) before splitting.

        Examples
        --------
        >>> from pfdea.synth.example import example_specimen_dir
        >>> m = JointModel.from_directory(example_specimen_dir())
        >>> m.name, m.side
        ('specimen_1', 'R')
        """
        from pfdea import mesh as pmesh
        from pfdea.layout import read_specimen

        spec = read_specimen(path)
        meshes = {}
        for key, f in spec.meshes.items():
            try:
                m = pmesh.load(f)
            except InputError:
                raise
            except Exception as err:  # unreadable file: name it
                raise InputError(f"{f}: cannot read mesh ({err})") from err
            if edge_mm is not None and key.endswith("cartilage"):
                m = pmesh.remesh(m, edge_mm)
            meshes[key] = m
        model = cls.from_meshes(meshes, spec.landmarks, side=spec.side, name=spec.name, info=spec.info)
        model.path = spec.path
        model.blocks_mr = spec.blocks_mr
        return model

    def trial_folders(self) -> list[tuple[str, int, Path]]:
        """``(position, trial, folder)`` of every trial under ``positions/`` (:func:`pfdea.layout.trial_folders`)."""
        from pfdea.layout import trial_folders

        if self.path is None:
            return []
        return trial_folders(self.path)


def block_frames(points: pd.DataFrame, where: str = "points") -> dict:
    """``T_world_block`` (pfdea.frames.block_frame) of every body's cube in a point table.

    Examples
    --------
    >>> import numpy as np
    >>> from pfdea.synth.specimens import block_points
    >>> df = block_points(np.eye(4), 30, np.random.default_rng(0), 0.0); df.insert(0, "body", "femur")
    >>> np.allclose(block_frames(df)["femur"], np.eye(4))
    True
    """
    from pfdea.frames import block_fit

    out = {}
    for body, g in points.groupby("body", sort=True):
        faces = {f: g.loc[g.face == f, ["x", "y", "z"]].to_numpy() for f in "xyz"}
        short = [f for f, p in faces.items() if len(p) < 3]
        if short:
            raise InputError(f"{where}: body {body!r} has fewer than 3 points on face(s) {short}")
        # the fit's warnings (units, plane residuals, outliers, squareness) are issued as FrameWarning,
        # which the study records in its provenance
        out[body] = block_fit(faces["x"], faces["y"], faces["z"], name=f"{where} ({body} cube)").transform
    return out


def posed_bodies(digitizer: pd.DataFrame, blocks_mr: pd.DataFrame, where: str = "digitizer") -> dict:
    """Experimental poses from digitised cubes (lab) and the same cubes in MR (seed Eq. 4.5).

    Returns ``T_lab_<body>`` (MR mesh -> lab) for every body in both tables and, relative to the
    femur, ``T_femur_<body>`` (MR mesh of the body -> femoral MR frame: apply it to the patella and
    keep the femur where it is).

    Examples
    --------
    >>> import numpy as np
    >>> from pfdea.synth.specimens import block_points
    >>> rng = np.random.default_rng(0)
    >>> mr = block_points(np.eye(4), 30, rng, 0.0); mr.insert(0, "body", "femur")
    >>> T = np.eye(4); T[:3, 3] = [5, 0, 0]
    >>> lab = block_points(T, 30, rng, 0.0); lab.insert(0, "body", "femur")
    >>> np.allclose(posed_bodies(lab, mr)["T_lab_femur"], T)
    True
    """
    from pfdea.frames import experimental_pose, invert

    lab = block_frames(digitizer, where)
    mr = block_frames(blocks_mr, "blocks_mr")
    out = {}
    for body in sorted(set(lab) & set(mr)):
        out[f"T_lab_{body}"] = experimental_pose(mr[body], lab[body])
    if "T_lab_femur" in out:
        inv_f = invert(out["T_lab_femur"])
        for body in sorted(set(lab) & set(mr)):
            if body != "femur":
                out[f"T_femur_{body}"] = inv_f @ out[f"T_lab_{body}"]
    return out


def load_position(path) -> dict:
    """Read one position/trial folder (:func:`pfdea.layout.read_trial_inputs`): ``position``,
    ``trial``, ``digitizer`` and ``pressure``.

    Examples
    --------
    >>> from pfdea.synth.example import example_specimen_dir
    >>> pos = load_position(example_specimen_dir() / "positions" / "15_ir5" / "trial_2")
    >>> pos["position"], pos["trial"], pos["pressure"].pressure.shape
    ('15_ir5', 2, (1, 44, 44))
    """
    from pfdea.layout import read_trial_inputs

    return read_trial_inputs(path)
