"""Aim 2: building the joint model and validating its contact stresses against pressure film (seed ch. 4).

The shared step is :func:`solve_position`: for one specimen position (a ``positions/<pos>/trial_<k>``
folder of the data layout (docs/architecture.md)) it poses the patella relative to the femur from the digitised
registration cubes and the same cubes in the MR frame (seed Eq. 4.5, :func:`pfdea.model.posed_bodies`),
solves the DEA contact (:func:`pfdea.contact.solve`, ``method="ray"`` or ``"seed"``, by default the
seed's material: E = 1 MPa, v = 0.42, linear law), summarises the medial and lateral facets
(:func:`pfdea.facets.summarize`) and reads the film of that position (:func:`pfdea.sensor.facet_metrics`,
the seed's boxed facet division). Model and film meet in one tidy table: one row per (specimen,
position, trial, method, source = ``model`` | ``film``, facet).

On top of it:

* :func:`validation_table` loops over specimens, the ten validation positions and both methods;
  :func:`facet_comparison` puts it in the layout of Tables 4.1/4.2 and :func:`agreement` recomputes
  the seed's statistics on it (Pearson r per facet and metric, lateral/medial ratios, Bland-Altman
  on the ratios) with the very function that recomputes them from the published tables
  (:func:`pfdea.datasets.recompute_validation`), so ours and the dissertation's are comparable key
  by key (:func:`published_agreement`).
* The map-level comparison the seed only did by eye: :func:`model_to_sensel_grid` resamples the
  model's stress onto the 44 x 44 sensel grid of the film, in the film's frame
  (:func:`film_geometry`: for the phantom, exactly where :func:`pfdea.synth.specimens.film_frame` puts the
  film), and :func:`map_metrics` gives the map correlation and the contact-area Dice coefficient.
* Model building (notebook 02): :func:`split_summary`, :func:`thickness_summary`, and the mesh
  convergence study :func:`convergence_study` / :func:`convergence_change` (seed Figure 4.3: 4.0 to
  0.25 mm; the seed found 1.4 % between 1 and 0.5 mm).

:func:`run` computes every table of notebooks 02 and 03 and saves them with provenance.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from pfdea.aims.tables import StudyTables, as_dataframes, merge_parameters
from pfdea.errors import InputError
from pfdea.layout import specimen_dir
from pfdea.paths import PROCESSED, RAW

__all__ = ["BASE_MATERIAL", "METRIC_COLUMNS", "CONVERGENCE_EDGES_MM", "SEED_CONVERGENCE_PCT",
           "FilmGeometry", "load_specimen", "resolve_trial", "position_pose", "solve_pose",
           "model_rows", "film_rows", "solve_position", "validation_positions", "validation_table",
           "facet_comparison", "lateral_medial", "agreement", "published_agreement", "film_geometry", "study_tables", "build", "DEFAULTS", "convergence_surfaces",
           "model_to_sensel_grid", "dice", "map_correlation", "map_metrics", "map_comparison",
           "split_summary", "thickness_summary", "convergence_study", "convergence_change",
           "building_published", "pose_recovery", "tables_41_42", "plot_split", "plot_maps", "plot_ratios", "plot_convergence",
           "plot_poses", "run"]

#: The seed's spring material (4.1.1.3): E = 1 MPa, v = 0.42, linear law.
def _base_material():
    from pfdea.contact import Material
    return Material(E=1.0, nu=0.42, law="linear")


BASE_MATERIAL = _base_material()
#: Facet metrics carried by every tidy row.
METRIC_COLUMNS = ("area_mm2", "mean_mpa", "peak_mpa", "force_n")
#: Mesh sizes of the seed's convergence study (4.1.1.2, Figure 4.3), mm.
CONVERGENCE_EDGES_MM = (4.0, 2.0, 1.0, 0.5, 0.25)
#: "average difference of 1.4 %" in mean and peak stress between the 1 mm and 0.5 mm meshes (4.1.1.2).
SEED_CONVERGENCE_PCT = 1.4
_KEYS = ["specimen", "position", "trial", "method", "source", "facet"]


# ------------------------------------------------------------------------------- one position
def load_specimen(folder, edge_mm: float | None = None):
    """Read a specimen folder into a :class:`pfdea.model.JointModel` (with its MR cube points).

    Parameters
    ----------
    folder : str or Path
        ``<raw>/specimens/<id>`` (data layout (docs/architecture.md)).
    edge_mm : float, optional
        Remesh the cartilage to this edge first.

    Examples
    --------
    >>> from pfdea.synth.example import example_specimen_dir
    >>> d = example_specimen_dir()
    >>> load_specimen(d).name
    'specimen_1'
    """
    from pfdea.model import JointModel

    model = JointModel.from_directory(folder, edge_mm=edge_mm)
    if model.blocks_mr is None:
        raise InputError(f"{Path(folder) / 'blocks_mr.csv'}: required for posing by cube frames, missing")
    return model


def resolve_trial(position_dir, trial: int | None = None) -> Path:
    """The trial folder of a position (:func:`pfdea.layout.trial_folder`): ``trial_<trial>``, or the
    lowest-numbered trial; its digitizer.csv must exist (nothing is substituted).

    Examples
    --------
    >>> from pfdea.synth.example import example_specimen_dir
    >>> resolve_trial(example_specimen_dir() / "positions" / "15_neutral").name
    'trial_1'
    """
    from pfdea.layout import trial_folder

    return trial_folder(position_dir, trial)


def position_pose(model, position_dir) -> dict:
    """Poses of a position from its digitised cubes and the MR cubes (seed Eq. 4.5).

    Returns the dict of :func:`pfdea.model.posed_bodies` (``T_lab_<body>``, ``T_femur_<body>``)
    plus ``position`` (str), ``trial`` (int), ``folder`` (Path) and ``pressure`` (SensorFrames or None).

    Examples
    --------
    >>> from pfdea.synth.example import example_specimen_dir
    >>> d = example_specimen_dir()
    >>> pose = position_pose(load_specimen(d), d / "positions" / "15_neutral")
    >>> pose["position"], pose["trial"], pose["T_femur_patella"].shape
    ('15_neutral', 1, (4, 4))
    """
    from pfdea.model import load_position, posed_bodies

    if getattr(model, "blocks_mr", None) is None:
        raise InputError(f"model {getattr(model, 'name', '')!r}: has no MR cube points (blocks_mr.csv); "
                         f"read it with load_specimen()")
    folder = resolve_trial(position_dir)
    pos = load_position(folder)
    poses = posed_bodies(pos["digitizer"], model.blocks_mr, where=str(folder / "digitizer.csv"))
    if "T_femur_patella" not in poses:
        raise InputError(f"{folder / 'digitizer.csv'}: needs femur and patella cube points (got bodies "
                         f"{sorted(set(pos['digitizer'].body))})")
    return {**poses, "position": pos["position"], "trial": pos["trial"], "folder": folder,
            "pressure": pos["pressure"]}


def solve_pose(model, T_femur_patella, material=None, method: str = "ray", max_depth_mm: float = 10.0):
    """DEA contact with the patella posed by ``T_femur_patella`` (MR patella -> femoral MR frame).

    Examples
    --------
    >>> import numpy as np
    >>> from pfdea.synth.specimens import specimen
    >>> m = specimen(1, edge_mm=3.0)
    >>> solve_pose(m, np.eye(4)).force_n    # the scan pose leaves a gap: no contact
    0.0
    """
    from pfdea.contact import solve

    material = BASE_MATERIAL if material is None else material
    patella = model.patella.cartilage.transformed(T_femur_patella)
    return solve(patella, model.femur.cartilage, material, method=method, max_depth_mm=max_depth_mm)


def model_rows(result, model) -> pd.DataFrame:
    """Facet rows (``facet`` + :data:`METRIC_COLUMNS`) of a contact result (pfdea.facets.summarize).

    Examples
    --------
    >>> import numpy as np
    >>> from pfdea.synth.specimens import specimen
    >>> m = specimen(1, edge_mm=3.0)
    >>> model_rows(solve_pose(m, np.eye(4)), m).facet.tolist()
    ['lateral', 'medial', 'total']
    """
    from pfdea.facets import summarize

    return summarize(result, model.patella.facet_labels)[["facet", *METRIC_COLUMNS]]


def film_rows(pressure, model, threshold_mpa: float = 0.0) -> pd.DataFrame:
    """Facet rows of a film frame by the seed's boxed division (pfdea.sensor.facet_metrics), with the
    specimen's ``medial_facet_width_fraction`` (specimen.json).

    Examples
    --------
    >>> import numpy as np
    >>> from pfdea.synth.specimens import specimen
    >>> m = specimen(1, edge_mm=3.0)
    >>> film_rows(m.experiments["0_neutral"][1]["pressure"], m).facet.tolist()
    ['lateral', 'medial', 'total']
    """
    from pfdea.sensor import facet_metrics

    fraction = (model.info or {}).get("medial_facet_width_fraction")
    if fraction is None:
        raise InputError(f"{getattr(model, 'name', 'model')}: specimen.json lacks "
                         f"'medial_facet_width_fraction' (caliper medial facet width / patellar width)")
    df = facet_metrics(pressure, fraction, side=model.side, threshold_mpa=threshold_mpa)
    return df[["facet", *METRIC_COLUMNS]]


def solve_position(model, position_dir, material=None, method: str = "ray", max_depth_mm: float = 10.0,
                   film: bool = True):
    """Solve one specimen position and read its film: the shared step of Aim 2 (and Appendix C).

    Parameters
    ----------
    model : pfdea.model.JointModel
        Read with :func:`load_specimen` (needs the MR cube points).
    position_dir : str or Path
        ``positions/<pos>/trial_<k>`` (or ``positions/<pos>``: its first trial).
    material : pfdea.contact.Material, optional
        Default :data:`BASE_MATERIAL` (E = 1 MPa, v = 0.42, linear).
    method : {"ray", "seed"}
        Contact method of :func:`pfdea.contact.solve`.
    max_depth_mm : float
        Deepest spring considered.
    film : bool
        Also read ``pressure.csv`` (rows with ``source == "film"``; none when the file is absent).

    Returns
    -------
    result : pfdea.contact.ContactResult
        Per patellar face, in the femoral MR frame.
    rows : pandas.DataFrame
        Columns ``specimen, position, trial, method, source, facet, area_mm2, mean_mpa, peak_mpa,
        force_n``; facets ``lateral, medial, total``; film rows carry the same ``method`` so that
        model and film pair up by key.

    Examples
    --------
    >>> from pfdea.synth.example import example_specimen_dir
    >>> d = example_specimen_dir()
    >>> res, rows = solve_position(load_specimen(d), d / "positions" / "15_neutral" / "trial_1")
    >>> rows.source.unique().tolist(), bool(res.force_n > 50)
    (['model', 'film'], True)
    """
    pose = position_pose(model, position_dir)
    result = solve_pose(model, pose["T_femur_patella"], material, method, max_depth_mm)
    parts = [model_rows(result, model).assign(source="model")]
    if film and pose["pressure"] is not None:
        parts.append(film_rows(pose["pressure"], model).assign(source="film"))
    rows = pd.concat(parts, ignore_index=True)
    rows.insert(0, "specimen", model.name)
    rows.insert(1, "position", pose["position"])
    rows.insert(2, "trial", pose["trial"])
    rows.insert(3, "method", method)
    return result, rows[[*_KEYS, *METRIC_COLUMNS]]


# ------------------------------------------------------------------------------ all positions
def validation_positions() -> list[str]:
    """Folder names of the ten validation positions, in the row order of Tables 4.1/4.2 (read from
    the transcribed Table 4.1).

    Examples
    --------
    >>> validation_positions()[:3]
    ['0_er5', '0_neutral', '0_ir5']
    """
    from pfdea.datasets import dissertation_table

    return list(dict.fromkeys(dissertation_table("4.1").position))


def _progress(iterable, desc, total=None, progress=True):
    if not progress:
        return iterable
    from tqdm.auto import tqdm
    return tqdm(iterable, desc=desc, total=total, disable=None, leave=False)


def validation_table(raw_dir=RAW, specimens=(1, 2), methods=("ray", "seed"), positions=None,
                     material=None, return_results: bool = False, progress: bool = True):
    """Model and film facet rows of every specimen, validation position (first trial) and method.

    Parameters
    ----------
    raw_dir : path
        Holds ``specimens/<id>/``.
    specimens : sequence of int or str
        Numbers (``specimen_<n>``) or folder names.
    methods : sequence of {"ray", "seed"}
    positions : sequence of str, optional
        Default :func:`validation_positions`.
    material : pfdea.contact.Material, optional
    return_results : bool
        Also return ``{(specimen, position, method): ContactResult}`` and ``{specimen: JointModel}``.

    Returns
    -------
    pandas.DataFrame (tidy, see :func:`solve_position`), or (DataFrame, results, models).

    Examples
    --------
    >>> from pfdea.synth.example import example_raw_dir
    >>> raw = example_raw_dir()
    >>> t = validation_table(raw, specimens=(1,), positions=["0_neutral"], progress=False)
    >>> len(t), sorted(t.method.unique())
    (12, ['ray', 'seed'])
    """
    positions = validation_positions() if positions is None else list(positions)
    parts, results, models = [], {}, {}
    jobs = [(s, p) for s in specimens for p in positions]
    current = None
    for spec, pos in _progress(jobs, "validation positions", len(jobs), progress):
        if spec != current:
            folder = specimen_dir(raw_dir, spec)
            model = models[spec] = load_specimen(folder)
            current = spec
        for method in methods:
            res, rows = solve_position(model, folder / "positions" / pos, material, method)
            parts.append(rows)
            results[(spec, pos, method)] = res
    table = pd.concat(parts, ignore_index=True)
    return (table, results, models) if return_results else table


def facet_comparison(table: pd.DataFrame) -> pd.DataFrame:
    """Tables 4.1/4.2 layout: one row per (specimen, position, method, facet) with ``exp_mean_mpa,
    dea_mean_mpa, exp_peak_mpa, dea_peak_mpa`` (exp = film, dea = model), positions in table order.

    Examples
    --------
    >>> rows = []
    >>> for src, v in (("model", 0.6), ("film", 0.3)):
    ...     for facet in ("lateral", "medial"):
    ...         rows.append(dict(specimen="specimen_1", position="0_er5", trial=1, method="ray", source=src,
    ...                          facet=facet, area_mm2=1.0, mean_mpa=v, peak_mpa=2 * v, force_n=v))
    >>> facet_comparison(pd.DataFrame(rows))[["facet", "exp_mean_mpa", "dea_peak_mpa"]].values.tolist()
    [['lateral', 0.3, 1.2], ['medial', 0.3, 1.2]]
    """
    need = set(_KEYS) | {"mean_mpa", "peak_mpa"}
    if not need <= set(table.columns):
        raise InputError(f"facet_comparison: table lacks columns {sorted(need - set(table.columns))}")
    t = table[table.facet.isin(["lateral", "medial"])]
    wide = t.pivot_table(index=["specimen", "position", "method", "facet"], columns="source",
                         values=["mean_mpa", "peak_mpa"], aggfunc="first")
    missing = {"model", "film"} - set(wide.columns.get_level_values(1))
    if missing:
        raise InputError(f"facet_comparison: no {sorted(missing)} rows to compare")
    out = pd.DataFrame({"exp_mean_mpa": wide[("mean_mpa", "film")], "dea_mean_mpa": wide[("mean_mpa", "model")],
                        "exp_peak_mpa": wide[("peak_mpa", "film")], "dea_peak_mpa": wide[("peak_mpa", "model")]})
    out = out.reset_index()
    order = {p: i for i, p in enumerate(validation_positions())}
    out["_o"] = out.position.map(lambda p: order.get(p, len(order)))
    out = out.sort_values(["specimen", "method", "_o", "position", "facet"]).drop(columns="_o")
    return out.reset_index(drop=True)


def lateral_medial(comparison: pd.DataFrame) -> pd.DataFrame:
    """Lateral / medial ratios of mean and peak stress per (specimen, method, position) (Figure 4.16),
    by :func:`pfdea.datasets.lateral_medial_ratios`.

    Examples
    --------
    >>> c = pd.DataFrame(dict(specimen=1, position="0_er5", method="ray", facet=["lateral", "medial"],
    ...                       exp_mean_mpa=[0.4, 0.2], dea_mean_mpa=[0.6, 0.3], exp_peak_mpa=[1.0, 0.5],
    ...                       dea_peak_mpa=[1.2, 1.2]))
    >>> lateral_medial(c)[["exp_mean_ratio", "dea_peak_ratio"]].values.tolist()
    [[2.0, 1.0]]
    """
    from pfdea.datasets import lateral_medial_ratios

    parts = []
    for method, g in comparison.groupby("method", sort=False):
        r = lateral_medial_ratios(g.drop(columns="method"))
        r.insert(1, "method", method)
        parts.append(r)
    return pd.concat(parts, ignore_index=True)


def agreement(comparison: pd.DataFrame) -> pd.DataFrame:
    """The seed's validation statistics (4.1.2, Appendix C) recomputed on our model-vs-film table,
    per method, with :func:`pfdea.datasets.recompute_validation` (the function that recomputes them
    from the published Tables 4.1/4.2): Pearson r/p per facet and metric, lateral/medial ratio r/p
    and Bland-Altman bias and 95 % limits (DEA - experiment).

    Returns
    -------
    DataFrame with columns ``method, key, value`` (keys as in recompute_validation).

    Examples
    --------
    >>> from pfdea.datasets import dissertation_table
    >>> t = pd.concat([dissertation_table("4.1"), dissertation_table("4.2")]).assign(method="published")
    >>> a = agreement(t).set_index("key")
    >>> round(float(a.loc["spec2_lateral_peak_pearson_r", "value"]), 3)
    0.898
    """
    from pfdea.datasets import recompute_validation

    rows = []
    for method, g in comparison.groupby("method", sort=False):
        specs = list(dict.fromkeys(g.specimen))
        if len(specs) != 2:
            raise InputError(f"agreement: needs exactly two specimens per method (like Tables 4.1/4.2), "
                             f"got {specs} for method {method!r}")
        stats = recompute_validation(g[g.specimen == specs[0]], g[g.specimen == specs[1]])
        rows += [{"method": method, "key": k, "value": float(v)} for k, v in stats.items()]
    return pd.DataFrame(rows)


def published_agreement(ours: pd.DataFrame) -> pd.DataFrame:
    """Our statistics beside the dissertation's: as reported in its text and as recomputed from its
    own Tables 4.1/4.2 (the two differ where the text used more positions or unrounded data; see
    notebook 00).

    Parameters
    ----------
    ours : DataFrame
        :func:`agreement` of the phantom table (``method, key, value``).

    Returns
    -------
    DataFrame with ``key, reported_in_text, recomputed_from_tables`` and one column
    ``phantom_<method>`` per method, for the keys of the correlations and Bland-Altman statistics.

    Examples
    --------
    >>> from pfdea.datasets import dissertation_table
    >>> t = pd.concat([dissertation_table("4.1"), dissertation_table("4.2")]).assign(method="ray")
    >>> p = published_agreement(agreement(t))
    >>> bool((p.recomputed_from_tables - p.phantom_ray).abs().max() < 1e-12)
    True
    >>> float(p.set_index("key").loc["spec1_lateral_peak_pearson_r", "reported_in_text"])
    0.08
    """
    from pfdea.datasets import all_reported, recompute_validation, section_tables

    pub = recompute_validation(**section_tables("validation"))
    text = all_reported().drop_duplicates("quantity").set_index("quantity")["value"]
    wide = ours.pivot_table(index="key", columns="method", values="value", aggfunc="first")
    wide.columns = [f"phantom_{c}" for c in wide.columns]
    keys = [k for k in pub if ("pearson" in k or "_ba_" in k or k.startswith("ba_")) and k in wide.index]
    out = pd.DataFrame({"key": keys, "reported_in_text": [float(text.get(k, np.nan)) for k in keys],
                        "recomputed_from_tables": [pub[k] for k in keys]})
    return out.merge(wide, left_on="key", right_index=True, how="left")


# ------------------------------------------------------------------------------ sensel grid
@dataclass(frozen=True, eq=False)
class FilmGeometry:
    """Where the pressure film lies on the patella.

    Attributes
    ----------
    T_film_patella : (4, 4) ndarray
        Rigid map from the patella's MR frame (the unposed mesh) to film coordinates (mm): the centre
        of sensel ``(r, c)`` is at ``((c + 0.5) dx, (r + 0.5) dy, 0)`` (pfdea.sensor convention:
        row 0 superior, columns toward the subject's right), film z points anterior (into the patella).
    rows, cols : int
    spacing_mm : (float, float)
        (row, column) spacing.
    projected : bool
        Weight each face's load by ``|n . z_film|`` (the force the film, a plane, sees), as the
        phantom's film does; False keeps stress x area.
    source : str
        How it was obtained ("phantom" or "patellar frame").

    Examples
    --------
    >>> g = FilmGeometry(np.eye(4))
    >>> g.sensel_area_mm2, g.rows
    (1.6129, 44)
    """
    T_film_patella: np.ndarray
    rows: int = 44
    cols: int = 44
    spacing_mm: tuple = (1.27, 1.27)
    projected: bool = True
    source: str = "given"

    def __post_init__(self):
        from pfdea.frames import check_rigid

        object.__setattr__(self, "T_film_patella", check_rigid(self.T_film_patella, name="T_film_patella"))
        if int(self.rows) < 1 or int(self.cols) < 1:
            raise InputError(f"FilmGeometry: rows and cols must be >= 1, got {self.rows} x {self.cols}")
        sp = tuple(float(s) for s in self.spacing_mm)
        if len(sp) != 2 or min(sp) <= 0:
            raise InputError(f"FilmGeometry: spacing_mm must be two positive lengths, got {self.spacing_mm!r}")
        object.__setattr__(self, "spacing_mm", sp)

    @property
    def sensel_area_mm2(self) -> float:
        return round(self.spacing_mm[0] * self.spacing_mm[1], 12)

    @property
    def size_mm(self) -> tuple:
        """(height, width) of the sensing area."""
        return self.rows * self.spacing_mm[0], self.cols * self.spacing_mm[1]


def film_geometry(model, rows: int = 44, cols: int = 44, spacing_mm=(1.27, 1.27)) -> FilmGeometry:
    """Film placement on a specimen's patella.

    When the specimen's data state where the film lay (``specimen.json`` ``film``, read by
    :func:`pfdea.layout.read_specimen`; the phantom generator writes it), that placement is used,
    for real and synthetic specimens alike (``source == "specimen.json"``). Otherwise the film is
    centred on the area-weighted centroid of the patellar articular surface, in the plane of the
    patellar frame's x (medial-lateral) and z (superior) axes (seed App. B.1.3 frame), with ``rows``
    x ``cols`` sensels of ``spacing_mm`` (``source == "patellar frame"``). Columns run toward the
    subject's right, row 0 superior.

    Examples
    --------
    >>> from pfdea.synth.example import example_model
    >>> g = film_geometry(example_model())
    >>> g.source, g.T_film_patella.shape
    ('specimen.json', (4, 4))
    """
    film = getattr(model, "film", None)
    if film is not None:
        return FilmGeometry(np.asarray(film.T_film_patella, float), int(film.rows), int(film.cols),
                            tuple(film.spacing_mm), True, "specimen.json")
    spacing = tuple(float(s) for s in spacing_mm)
    frame = model.patella.frame
    if frame is None:
        raise InputError(f"{model.name}: the patella has no facet frame (landmarks); cannot place the film")
    cart = model.patella.cartilage
    local = (cart.centers - frame[:3, 3]) @ frame[:3, :3]
    c = (cart.areas @ local) / cart.areas.sum()
    height, width = rows * spacing[0], cols * spacing[1]
    R = np.vstack([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])   # film axes in the frame
    T_film_frame = np.eye(4)
    T_film_frame[:3, :3] = R
    T_film_frame[:3, 3] = [width / 2, height / 2, 0.0] - R @ c
    from pfdea.frames import invert
    return FilmGeometry(T_film_frame @ invert(frame), rows, cols, spacing, True, "patellar frame")


def model_to_sensel_grid(result, model, geometry: FilmGeometry | None = None) -> np.ndarray:
    """Resample the model's contact stress onto the film's sensel grid (MPa, ``(rows, cols)``).

    Each patellar face (unposed, MR frame: the film moves with the patella) is mapped into the film
    frame; its load ``stress x area`` (x ``|n . z_film|`` when ``geometry.projected``) goes to the
    sensel containing its centroid; a sensel's pressure is its load / sensel area. Hence
    ``grid.sum() * sensel_area`` is the (projected) model force on the film; faces outside the
    film are dropped.

    Parameters
    ----------
    result : pfdea.contact.ContactResult
    model : pfdea.model.JointModel or pfdea.contact.Cartilage
        The model (its patellar cartilage is used), or the patellar Cartilage in the frame that
        ``geometry.T_film_patella`` maps from.
    geometry : FilmGeometry, optional
        Default :func:`film_geometry` of the model.

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> from pfdea.contact import Cartilage, Material, solve
    >>> sq = np.array([[-1.0, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]])
    >>> femur = Cartilage(trimesh.Trimesh(10 * sq, [[0, 1, 2], [0, 2, 3]]), [2.0, 2.0], min_area_mm2=0, min_faces=0)
    >>> pat = Cartilage(trimesh.Trimesh(5 * sq - [0, 0, 0.5], [[0, 2, 1], [0, 3, 2]]), [2.0, 2.0], min_area_mm2=0, min_faces=0)
    >>> res = solve(pat, femur, Material())
    >>> T = np.eye(4); T[:2, 3] = 20.0
    >>> g = model_to_sensel_grid(res, pat, FilmGeometry(T))
    >>> round(float(g.sum() * 1.6129), 2), round(res.force_n, 2)
    (31.91, 31.91)
    """
    from pfdea.contact import Cartilage, ContactResult

    if not isinstance(result, ContactResult):
        raise InputError(f"result: expected a pfdea.contact.ContactResult, got {type(result).__name__}")
    cart = model if isinstance(model, Cartilage) else getattr(getattr(model, "patella", None), "cartilage", None)
    if not isinstance(cart, Cartilage):
        raise InputError(f"model: expected a JointModel or the patellar Cartilage, got {type(model).__name__}")
    if cart.n_faces != len(result.stress):
        raise InputError(f"result has {len(result.stress)} patellar faces but the model's patella has "
                         f"{cart.n_faces}: not the same mesh")
    if geometry is None:
        geometry = film_geometry(model)
    if not isinstance(geometry, FilmGeometry):
        raise InputError(f"geometry: expected a FilmGeometry, got {type(geometry).__name__}")
    T = geometry.T_film_patella
    p = cart.centers @ T[:3, :3].T + T[:3, 3]
    load = result.stress * cart.areas
    if geometry.projected:
        load = load * np.abs(cart.normals @ T[2, :3])
    dy, dx = geometry.spacing_mm
    col = np.floor(p[:, 0] / dx).astype(np.int64)
    row = np.floor(p[:, 1] / dy).astype(np.int64)
    ok = (col >= 0) & (col < geometry.cols) & (row >= 0) & (row < geometry.rows) & (load > 0)
    flat = np.bincount(row[ok] * geometry.cols + col[ok], weights=load[ok],
                       minlength=geometry.rows * geometry.cols)
    return flat.reshape(geometry.rows, geometry.cols) / (dx * dy)


def dice(a, b) -> float:
    """Dice coefficient ``2 |A & B| / (|A| + |B|)`` of two boolean maps (1 when both are empty).

    Examples
    --------
    >>> dice([[1, 1], [0, 0]], [[1, 0], [0, 0]])
    0.6666666666666666
    """
    a, b = np.asarray(a, bool), np.asarray(b, bool)
    if a.shape != b.shape:
        raise InputError(f"dice: maps differ in shape, {a.shape} vs {b.shape}")
    total = int(a.sum() + b.sum())
    return 1.0 if total == 0 else float(2.0 * (a & b).sum() / total)


def map_correlation(a, b, threshold_mpa: float = 0.0) -> float:
    """Pearson r of two pressure maps over the sensels loaded (> threshold) in either one.

    Examples
    --------
    >>> a = np.array([[0.0, 1.0], [2.0, 3.0]])
    >>> round(map_correlation(a, 2 * a), 6)
    1.0
    """
    from pfdea.stats import pearson

    a, b = np.asarray(a, float), np.asarray(b, float)
    if a.shape != b.shape:
        raise InputError(f"map_correlation: maps differ in shape, {a.shape} vs {b.shape}")
    valid = np.isfinite(a) & np.isfinite(b)          # blank film sensels (NaN) are left out
    union = ((a > threshold_mpa) | (b > threshold_mpa)) & valid
    if union.sum() < 3:
        raise InputError(f"map_correlation: fewer than 3 loaded sensels ({int(union.sum())})")
    return float(pearson(a[union], b[union])[0])


def map_metrics(model_grid, film_grid, sensel_area_mm2: float = 1.6129, threshold_mpa: float = 0.0) -> dict:
    """Map-level agreement of a resampled model map and a film map (same grid).

    Returns ``map_r`` (:func:`map_correlation`), ``dice`` (loaded = pressure > threshold),
    ``model_area_mm2``, ``film_area_mm2``, ``model_force_n``, ``film_force_n`` (sum of p x sensel area).

    Examples
    --------
    >>> a = np.zeros((4, 4)); a[1:3, 1:3] = [[1.0, 2.0], [3.0, 4.0]]
    >>> m = map_metrics(a, a, sensel_area_mm2=1.0)
    >>> m["dice"], round(m["map_r"], 6), m["film_force_n"]
    (1.0, 1.0, 10.0)
    """
    a, b = np.asarray(model_grid, float), np.asarray(film_grid, float)
    valid = np.isfinite(a) & np.isfinite(b)          # blank film sensels (NaN) are left out of both maps
    a, b = np.where(valid, a, 0.0), np.where(valid, b, 0.0)
    la, lb = (a > threshold_mpa) & valid, (b > threshold_mpa) & valid
    out = {"map_r": map_correlation(np.where(valid, a, np.nan), np.where(valid, b, np.nan), threshold_mpa),
           "dice": dice(la, lb),
           "model_area_mm2": float(la.sum() * sensel_area_mm2), "film_area_mm2": float(lb.sum() * sensel_area_mm2),
           "model_force_n": float(a.sum() * sensel_area_mm2), "film_force_n": float(b.sum() * sensel_area_mm2)}
    return out


def _film_threshold(model) -> float:
    return float(((model.info or {}).get("film_model") or {}).get("threshold_mpa", 0.0))


def map_comparison(results: dict, models: dict, raw_dir=RAW, threshold_mpa: float | None = None):
    """Per (specimen, position, method): the model map on the sensel grid vs the film map.

    Parameters
    ----------
    results, models : dict
        From ``validation_table(..., return_results=True)``.
    threshold_mpa : float, optional
        Loaded-sensel threshold for both maps; default the film's noise threshold from specimen.json
        (``film_model.threshold_mpa``; 0 when absent).

    Returns
    -------
    table : DataFrame
        ``specimen, position, method`` + :func:`map_metrics` + ``model_total_force_n`` (the
        unprojected DEA force).
    grids : dict
        ``(specimen, position, method) -> (model_grid, film_grid)``.

    Examples
    --------
    >>> from pfdea.synth.example import example_raw_dir
    >>> raw = example_raw_dir()
    >>> _, res, mods = validation_table(raw, (1,), ("ray",), ["15_ir5"], return_results=True, progress=False)
    >>> t, grids = map_comparison(res, mods, raw)
    >>> bool(0 < t.dice.iloc[0] <= 1)
    True
    """
    rows, grids = [], {}
    geometries = {spec: film_geometry(m) for spec, m in models.items()}
    for (spec, pos, method), res in results.items():
        model = models[spec]
        pose = position_pose(model, specimen_dir(raw_dir, spec) / "positions" / pos)
        if pose["pressure"] is None:
            continue
        film = pose["pressure"].pressure[0]
        g = geometries[spec]
        if film.shape != (g.rows, g.cols):
            g = dataclasses.replace(g, rows=film.shape[0], cols=film.shape[1],
                                    spacing_mm=pose["pressure"].spacing_mm)
        grid = model_to_sensel_grid(res, model, g)
        thr = _film_threshold(model) if threshold_mpa is None else float(threshold_mpa)
        m = map_metrics(grid, film, g.sensel_area_mm2, thr)
        rows.append({"specimen": model.name, "position": pos, "method": method, **m,
                     "model_total_force_n": res.force_n})
        grids[(spec, pos, method)] = (grid, film)
    return pd.DataFrame(rows), grids


# ------------------------------------------------------------------------------ model building
def split_summary(model) -> pd.DataFrame:
    """Faces and area of the articular and subchondral classes of each cartilage (App. B.1.1-B.1.2).

    Examples
    --------
    >>> from pfdea.synth.specimens import specimen
    >>> split_summary(specimen(1, edge_mm=3.0))[["body", "surface"]].values.tolist()[:2]
    [['femur', 'articular'], ['femur', 'subchondral']]
    """
    rows = []
    for body in (model.femur, model.patella):
        for surface, mesh in (("articular", body.articular), ("subchondral", body.subchondral)):
            if mesh is None:
                continue
            rows.append({"body": body.name, "surface": surface, "n_faces": int(len(mesh.faces)),
                         "area_mm2": float(mesh.area)})
    df = pd.DataFrame(rows)
    df["fraction_of_faces"] = df.n_faces / df.groupby("body").n_faces.transform("sum")
    return df


def thickness_summary(model) -> pd.DataFrame:
    """Area-weighted mean, SD, min and max of each articular cartilage's thickness (mm), with the
    seed's specimen means where known (4.1.2.1-4.1.2.2: patella 3.6 / 2.8 mm, femur 2.6 / 2.3 mm).

    Examples
    --------
    >>> from pfdea.synth.specimens import specimen
    >>> t = thickness_summary(specimen(1, edge_mm=3.0)).set_index("body")
    >>> bool(t.loc["patella", "mean_mm"] > t.loc["femur", "mean_mm"])
    True
    """
    seed = {"specimen_1": {"patella": 3.6, "femur": 2.6}, "specimen_2": {"patella": 2.8, "femur": 2.3}}
    rows = []
    for body in (model.femur, model.patella):
        t, a = body.cartilage.thickness, body.cartilage.areas
        mean = float(a @ t / a.sum())
        rows.append({"body": body.name, "mean_mm": mean, "sd_mm": float(np.sqrt(a @ (t - mean) ** 2 / a.sum())),
                     "min_mm": float(t.min()), "max_mm": float(t.max()),
                     "seed_mean_mm": seed.get(model.name, {}).get(body.name, np.nan)})
    return pd.DataFrame(rows)


def convergence_surfaces(folder, edge_mm: float) -> dict:
    """The specimen's four surfaces at one mesh size, for the convergence study.

    Read from ``convergence/edge_<e>mm/`` when the specimen has it (the phantom writes the same
    surfaces sampled at each size there, as a segmentation remeshed at several sizes would be);
    otherwise the specimen's own cartilage is remeshed to ``edge_mm`` (:func:`pfdea.mesh.remesh`)
    and its bones kept.

    Examples
    --------
    >>> from pfdea.synth.example import example_specimen_dir
    >>> sorted(convergence_surfaces(example_specimen_dir(), 4.0))
    ['femur_bone', 'femur_cartilage', 'patella_bone', 'patella_cartilage']
    """
    from pfdea import mesh as pmesh
    from pfdea.layout import SPECIMEN_MESHES, find_mesh

    folder = Path(folder)
    sub = folder / "convergence" / f"edge_{float(edge_mm):g}mm"
    if sub.is_dir():
        return {name: pmesh.load(find_mesh(sub, name)) for name in SPECIMEN_MESHES}
    out = {}
    for name in SPECIMEN_MESHES:
        m = pmesh.load(find_mesh(folder, name))
        out[name] = pmesh.remesh(m, float(edge_mm)) if name.endswith("cartilage") else m
    return out


def convergence_study(raw_dir=RAW, specimen=1, position: str = "15_neutral", edges=CONVERGENCE_EDGES_MM,
                      methods=("ray", "seed"), material=None, max_depth_mm: float = 10.0,
                      progress: bool = True) -> pd.DataFrame:
    """Mesh convergence (seed 4.1.1.2, Figure 4.3): the specimen's surfaces at each edge length
    (:func:`convergence_surfaces`), the model rebuilt, posed by the position's cube frames (the same
    pose for every mesh) and solved.

    ``max_depth_mm`` is the spring search depth (default the seed's 10 mm, as :func:`pfdea.contact.solve`).
    The table's ``max_depth_found_mm`` shows it was not reached.

    Returns
    -------
    DataFrame: ``edge_mm, method, n_patella_faces, n_femur_faces, facet`` + :data:`METRIC_COLUMNS` +
    ``max_depth_found_mm``.

    Examples
    --------
    >>> from pfdea.synth.example import example_specimen_dir
    >>> raw = example_specimen_dir().parent.parent
    >>> c = convergence_study(raw, edges=(4.0, 3.0), methods=("ray",), progress=False)
    >>> c.edge_mm.unique().tolist()
    [4.0, 3.0]
    """
    from pfdea.model import JointModel

    folder = specimen_dir(raw_dir, specimen)
    base = load_specimen(folder)
    pose = position_pose(base, folder / "positions" / position)
    rows = []
    for edge in _progress(list(edges), "mesh sizes", len(edges), progress):
        meshes = convergence_surfaces(folder, edge)
        model = JointModel.from_meshes(meshes, base.landmarks, side=base.side, name=base.name, info=base.info)
        for method in methods:
            res = solve_pose(model, pose["T_femur_patella"], material, method, max_depth_mm)
            df = model_rows(res, model)
            df.insert(0, "edge_mm", float(edge))
            df.insert(1, "method", method)
            df.insert(2, "n_patella_faces", model.patella.cartilage.n_faces)
            df.insert(3, "n_femur_faces", model.femur.cartilage.n_faces)
            df["max_depth_found_mm"] = float(res.depth.max(initial=0.0))
            rows.append(df)
    return pd.concat(rows, ignore_index=True)


def convergence_change(study: pd.DataFrame) -> pd.DataFrame:
    """Percent change of mean and peak stress and force from each mesh to the next finer one, and
    their "average difference" (mean of the absolute mean and peak changes, the seed's 1.4 % measure).

    Examples
    --------
    >>> s = pd.DataFrame(dict(edge_mm=[1.0, 0.5], method="ray", facet="total", mean_mpa=[1.0, 1.02],
    ...                       peak_mpa=[2.0, 2.0], force_n=[10.0, 10.0]))
    >>> convergence_change(s)[["from_mm", "to_mm", "avg_stress_change_pct"]].values.round(3).tolist()
    [[1.0, 0.5, 1.0]]
    """
    rows = []
    for (method, facet), g in study.groupby(["method", "facet"], sort=False):
        g = g.sort_values("edge_mm", ascending=False)
        for (_, a), (_, b) in zip(g.iloc[:-1].iterrows(), g.iloc[1:].iterrows()):
            ch = {m: 100.0 * (b[m] - a[m]) / a[m] if a[m] else np.nan for m in ("mean_mpa", "peak_mpa", "force_n")}
            rows.append({"method": method, "facet": facet, "from_mm": a.edge_mm, "to_mm": b.edge_mm,
                         "mean_change_pct": ch["mean_mpa"], "peak_change_pct": ch["peak_mpa"],
                         "force_change_pct": ch["force_n"],
                         "avg_stress_change_pct": 0.5 * (abs(ch["mean_mpa"]) + abs(ch["peak_mpa"]))})
    return pd.DataFrame(rows)


def building_published(change: pd.DataFrame, thickness: pd.DataFrame) -> pd.DataFrame:
    """The seed's model-building numbers beside the phantom's: the 1 -> 0.5 mm "average difference"
    of mean and peak stress (4.1.1.2: 1.4 %; ours averaged over the two facets, per method; also
    0.5 -> 0.25 mm, which the seed does not quote) and the specimens' mean cartilage thickness.

    Parameters
    ----------
    change : DataFrame
        :func:`convergence_change`.
    thickness : DataFrame
        :func:`thickness_summary` rows with a ``specimen`` column.

    Examples
    --------
    >>> ch = pd.DataFrame(dict(method="ray", facet=["lateral", "medial"], from_mm=1.0, to_mm=0.5,
    ...                        avg_stress_change_pct=[1.0, 2.0]))
    >>> th = pd.DataFrame(dict(specimen="specimen_1", body=["femur"], mean_mm=[2.5], seed_mean_mm=[2.6]))
    >>> building_published(ch, th).phantom.tolist()
    [1.5, 2.5]
    """
    rows = []
    facets = change[change.facet != "total"]
    for method in dict.fromkeys(facets.method):
        for a, b, seed in ((1.0, 0.5, SEED_CONVERGENCE_PCT), (0.5, 0.25, np.nan)):
            sel = facets[(facets.method == method) & np.isclose(facets.from_mm, a) & np.isclose(facets.to_mm, b)]
            if len(sel):
                rows.append({"quantity": f"mean |change| of facet mean & peak stress {a:g} -> {b:g} mm (%), {method}",
                             "dissertation": seed, "phantom": float(sel.avg_stress_change_pct.mean())})
    for _, t in thickness.iterrows():
        rows.append({"quantity": f"{t.specimen} {t.body} mean cartilage thickness (mm)",
                     "dissertation": t.seed_mean_mm, "phantom": t.mean_mm})
    return pd.DataFrame(rows)

def pose_recovery(model, positions=None) -> pd.DataFrame:
    """How well the cube frames recover the phantom's true patellar pose (specimen.json
    ``true_poses``): rotation (degrees) and translation (mm) error of ``T_femur_patella`` per trial.

    Examples
    --------
    >>> from pfdea.synth.example import example_specimen_dir
    >>> d = example_specimen_dir()
    >>> e = pose_recovery(load_specimen(d), ["15_neutral"])
    >>> bool((e.rotation_error_deg < 0.5).all())
    True
    """
    from pfdea.frames import invert, rotation_angle_deg

    truth = (model.info or {}).get("true_poses")
    if not truth:
        raise InputError(f"{model.name}: specimen.json has no 'true_poses' (only phantom specimens know them)")
    if model.path is None:
        raise InputError(f"{model.name}: read the model from its folder (load_specimen) to find its positions")
    rows = []
    for pos, k, folder in sorted(model.trial_folders(), key=lambda t: str(t[2])):
        if positions is not None and pos not in positions:
            continue
        key = f"{pos}/trial_{k}"
        if key not in truth:
            continue
        T_true = np.asarray(truth[key]["T_femur_patella"], float).reshape(4, 4)
        T = position_pose(model, folder)["T_femur_patella"]
        err = invert(T_true) @ T
        rows.append({"specimen": model.name, "position": pos, "trial": k,
                     "rotation_error_deg": rotation_angle_deg(err),
                     "translation_error_mm": float(np.linalg.norm(T[:3, 3] - T_true[:3, 3]))})
    return pd.DataFrame(rows)


def tables_41_42(comparison: pd.DataFrame, specimen) -> pd.DataFrame:
    """One specimen's comparison in the layout of Tables 4.1/4.2, methods side by side: rows
    (position, facet); columns ``exp_mean_mpa``, ``dea_mean_mpa`` per method, ``exp_peak_mpa``,
    ``dea_peak_mpa`` per method.

    Examples
    --------
    >>> c = pd.DataFrame(dict(specimen="s", position="0_er5", method=["ray", "seed"], facet="lateral",
    ...                       exp_mean_mpa=0.2, dea_mean_mpa=[0.5, 0.6], exp_peak_mpa=0.4, dea_peak_mpa=1.0))
    >>> list(tables_41_42(c, "s").columns)
    ['exp_mean_mpa', 'dea_mean_mpa_ray', 'dea_mean_mpa_seed', 'exp_peak_mpa', 'dea_peak_mpa_ray', 'dea_peak_mpa_seed']
    """
    c = comparison[comparison.specimen == specimen]
    if c.empty:
        raise InputError(f"tables_41_42: no rows of specimen {specimen!r}")
    order = list(dict.fromkeys(c.position))
    methods = list(dict.fromkeys(c.method))
    first = c[c.method == methods[0]].set_index(["position", "facet"])
    out = pd.DataFrame(index=first.index)
    for metric in ("mean", "peak"):
        out[f"exp_{metric}_mpa"] = first[f"exp_{metric}_mpa"]
        for m in methods:
            out[f"dea_{metric}_mpa_{m}"] = c[c.method == m].set_index(["position", "facet"])[f"dea_{metric}_mpa"]
    return out.reindex(pd.MultiIndex.from_product([order, ["lateral", "medial"]], names=["position", "facet"]))


def plot_split(ax, body, axis: int = 0, at_mm: float | None = None):
    """Figures B.1/B.2 style: a section of a cartilage solid with its faces coloured by class
    (articular blue, subchondral orange), cut by the plane ``coordinate[axis] = at_mm`` (default
    through the area centroid of the articular surface), drawn in the two other coordinates.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import matplotlib.pyplot as plt
    >>> from pfdea.synth.specimens import specimen
    >>> ax = plot_split(plt.subplots()[1], specimen(1, edge_mm=3.0).patella, axis=2)
    """
    import trimesh
    from matplotlib.collections import LineCollection

    if axis not in (0, 1, 2):
        raise InputError(f"plot_split: axis must be 0, 1 or 2, got {axis!r}")
    art = body.articular
    if at_mm is None:
        at_mm = float(art.area_faces @ art.triangles_center[:, axis] / art.area)
    normal = np.eye(3)[axis]
    origin = normal * at_mm
    others = [k for k in range(3) if k != axis]
    for mesh, colour, label in ((body.subchondral, "tab:orange", "subchondral"), (art, "tab:blue", "articular")):
        if mesh is None:
            continue
        seg = trimesh.intersections.mesh_plane(mesh, normal, origin)
        if len(seg):
            ax.add_collection(LineCollection(seg[:, :, others], colors=colour, linewidths=2, label=label))
    v = body.cartilage_mesh.vertices if body.cartilage_mesh is not None else art.vertices
    near = np.abs(v[:, axis] - at_mm) < 3.0
    pts = v[near][:, others] if near.any() else v[:, others]
    pad = 2.0
    ax.set_xlim(pts[:, 0].min() - pad, pts[:, 0].max() + pad)
    ax.set_ylim(pts[:, 1].min() - pad, pts[:, 1].max() + pad)
    ax.set_aspect("equal")
    names = "xyz"
    ax.set_xlabel(f"{names[others[0]]} (mm)")
    ax.set_ylabel(f"{names[others[1]]} (mm)")
    ax.legend(loc="best", fontsize=8)
    ax.set_title(f"{body.name} cartilage, section {names[axis]} = {at_mm:.1f} mm", fontsize=10)
    return ax


def plot_maps(axes, model, result, film, geometry=None, vmax=None, title="", scale=None):
    """Figures 4.10-4.15 style: film map, model on the sensel grid and the model's face map in the
    film frame, side by side on three axes (same colour scale, film orientation: row 0 superior,
    columns toward the subject's right; medial / lateral written on each map).

    The colour scale is ``scale`` (a :class:`pfdea.viz.style.ColorScale` shared by a whole
    comparison, see ``plot_map_grid``), else 0 to ``vmax``, else chosen from these three maps
    (99th percentile of their loaded values). Returns the axes.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import matplotlib.pyplot as plt
    >>> from pfdea.synth.specimens import specimen
    >>> m = specimen(1, edge_mm=3.0); tr = m.experiments["15_ir5"][1]
    >>> axes = plot_maps(plt.subplots(1, 3)[1], m, solve_pose(m, tr["pose"]["T_femur_patella"]), tr["pressure"])
    >>> [ax.get_ylabel() for ax in axes]
    ['film row (mm)', '', '']
    """
    from pfdea.viz import plots, style

    geometry = film_geometry(model) if geometry is None else geometry
    film = np.asarray(film, float)
    grid = model_to_sensel_grid(result, model, geometry)
    if scale is None:
        stress = np.asarray(result.stress, float)[np.asarray(result.in_contact, bool)]
        scale = style.color_scale([film, grid, stress], vmax=vmax)
    plots.sensor_map(axes[0], film, geometry.spacing_mm, colorbar=False, scale=scale)
    axes[0].set_title(f"film {title}".strip())
    plots.sensor_map(axes[1], grid, geometry.spacing_mm, colorbar=False, scale=scale)
    axes[1].set_title("DEA on the sensel grid")
    plots.face_map(axes[2], model.patella.articular, result.stress, T_frame_world=geometry.T_film_patella,
                   axes=(0, 1), mask=result.in_contact, colorbar=False, scale=scale)
    h, w = geometry.size_mm
    axes[2].set_xlim(0, w); axes[2].set_ylim(h, 0)
    axes[2].set_title("DEA per face (film frame)")
    left, right = style.side_words(getattr(model, "side", "R"), "right")
    for k, ax in enumerate(axes[:3]):
        ax.set_xlabel("film column (mm)")
        ax.set_ylabel("film row (mm)" if k == 0 else "")   # one y label per row: the panels share it
        style.orient(ax, left, right)
    return axes


def plot_map_grid(model, results: dict, films: dict, geometry=None, percentile: float | None = None,
                  method: str = ""):
    """Film vs model stress maps of one specimen (Figures 4.10-4.15): one row per position
    (:func:`plot_maps`), all panels on one colour scale chosen from the data of the whole
    comparison (the ``percentile`` of the loaded film, sensel-grid and face values; default
    :data:`pfdea.viz.style.CAP_PERCENTILE`), one colour bar stating the cap.

    Parameters
    ----------
    model : JointModel
    results : dict position -> ContactResult
    films : dict position -> (rows, cols) film pressure (MPa)

    Returns
    -------
    matplotlib Figure

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> from pfdea.synth.specimens import specimen
    >>> m = specimen(1, edge_mm=3.0); tr = m.experiments["15_ir5"][1]
    >>> fig = plot_map_grid(m, {"15_ir5": solve_pose(m, tr["pose"]["T_femur_patella"])}, {"15_ir5": tr["pressure"]})
    >>> len(fig.axes)   # three maps and the colour bar
    4
    """
    import matplotlib.pyplot as plt

    from pfdea.viz import style

    positions = [p for p in results if p in films]
    missing = sorted(set(results) ^ set(films))
    if missing or not positions:
        raise InputError(f"plot_map_grid: results and films must have the same positions; unmatched {missing}")
    geometry = film_geometry(model) if geometry is None else geometry
    values = []
    for pos in positions:
        res = results[pos]
        values += [np.asarray(films[pos], float), model_to_sensel_grid(res, model, geometry),
                   np.asarray(res.stress, float)[np.asarray(res.in_contact, bool)]]
    scale = style.color_scale(values, percentile=style.CAP_PERCENTILE if percentile is None else percentile)
    fig, axes = plt.subplots(len(positions), 3, figsize=(10, 3.2 * len(positions)), squeeze=False,
                             layout="constrained")
    for row, pos in zip(axes, positions):
        plot_maps(row, model, results[pos], films[pos], geometry, title=f"{model.name} {pos}", scale=scale)
    style.colorbar(fig, axes[0, 2].collections[-1], axes, scale, "contact stress", "MPa", shrink=0.5)
    fig.suptitle(f"{model.name}: film vs DEA{f' ({method})' if method else ''}, one colour scale for all panels")
    return fig


def plot_ratios(axes, ratios, specimen, positions=None):
    """Figure 4.16 style: lateral/medial ratio of mean (axes[0]) and peak (axes[1]) stress per
    position: film and each method's DEA as grouped bars.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import matplotlib.pyplot as plt
    >>> r = pd.DataFrame(dict(specimen="s", method=["ray", "seed"], position="0_er5", exp_mean_ratio=0.8,
    ...                       dea_mean_ratio=[0.7, 0.75], exp_peak_ratio=0.9, dea_peak_ratio=[0.6, 0.65]))
    >>> axes = plot_ratios(plt.subplots(2, 1)[1], r, "s")
    """
    r = ratios[ratios.specimen == specimen]
    methods = list(dict.fromkeys(r.method))
    positions = list(dict.fromkeys(r.position)) if positions is None else list(positions)
    x = np.arange(len(positions))
    width = 0.8 / (1 + len(methods))
    for ax, metric in zip(axes, ("mean", "peak")):
        first = r[r.method == methods[0]].set_index("position").reindex(positions)
        ax.bar(x, first[f"exp_{metric}_ratio"], width, label="film", color="0.4")
        for k, m in enumerate(methods, start=1):
            d = r[r.method == m].set_index("position").reindex(positions)
            ax.bar(x + k * width, d[f"dea_{metric}_ratio"], width, label=f"DEA ({m})")
        ax.axhline(1.0, color="k", linewidth=0.8)
        ax.set_xticks(x + 0.5 * len(methods) * width, positions, rotation=45, ha="right", fontsize=8)
        ax.set_ylabel(f"lateral / medial {metric} stress (ratio, no unit)")
        ax.set_xlabel("knee position (flexion ° _ alignment)")
        ax.legend(fontsize=8)
    axes[0].set_title(str(specimen))
    return axes


def plot_convergence(axes, study, facet: str = "total"):
    """Figure 4.3 style: mean stress, peak stress and force against the mesh edge (log axis), per method.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import matplotlib.pyplot as plt
    >>> s = pd.DataFrame(dict(edge_mm=[1.0, 0.5], method="ray", facet="total", mean_mpa=[1.0, 1.02],
    ...                       peak_mpa=[2.0, 2.0], force_n=[10.0, 10.0]))
    >>> axes = plot_convergence(plt.subplots(1, 3)[1], s)
    """
    s = study[study.facet == facet]
    for ax, col, label in zip(axes, ("mean_mpa", "peak_mpa", "force_n"),
                              ("mean stress (MPa)", "peak stress (MPa)", "force (N)")):
        for method, g in s.groupby("method", sort=False):
            g = g.sort_values("edge_mm")
            ax.plot(g.edge_mm, g[col], "o-", label=method)
        ax.set_xscale("log")
        ax.invert_xaxis()
        edges = sorted(s.edge_mm.unique())
        ax.set_xticks(edges, [f"{e:g}" for e in edges])
        ax.minorticks_off()
        ax.set_xlabel("mesh edge (mm)")
        ax.set_ylabel(label)
        ax.legend(fontsize=8)
    axes[0].set_title(f"{facet} facet" if facet != "total" else "whole patella")
    return axes


def plot_poses(ax, model, pose, view=(1, 2), n_points: int = 4000, seed: int = 0):
    """Figure 4.5 idea: the patella at its MR pose and at a lab position (femoral MR frame), sagittal
    view by default (y anterior, z superior), with the registration cubes' digitised faces.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import matplotlib.pyplot as plt
    >>> from pfdea.synth.specimens import specimen
    >>> m = specimen(1, edge_mm=3.0)
    >>> ax = plot_poses(plt.subplots()[1], m, {"T_femur_patella": np.eye(4), "position": "scan"})
    """
    from pfdea.frames import apply

    rng = np.random.default_rng(seed)

    def sample(v):
        v = np.asarray(v)
        return v[rng.choice(len(v), min(n_points, len(v)), replace=False)]

    i, j = view
    fb = sample(model.femur.bone.vertices)
    ax.scatter(fb[:, i], fb[:, j], s=0.3, c="0.75", label="femur (MR)")
    pb = sample(model.patella.bone.vertices)
    ax.scatter(pb[:, i], pb[:, j], s=0.3, c="tab:blue", label="patella at MR pose")
    moved = apply(pose["T_femur_patella"], pb)
    ax.scatter(moved[:, i], moved[:, j], s=0.3, c="tab:red", label=f"patella at {pose.get('position', 'lab')}")
    if model.blocks_mr is not None:
        cube = model.blocks_mr[model.blocks_mr.body == "patella"][["x", "y", "z"]].to_numpy()
        cube = cube[:: max(1, len(cube) // 300)]
        ax.scatter(cube[:, i], cube[:, j], s=1, c="tab:blue", marker="s")
        mc = apply(pose["T_femur_patella"], cube)
        ax.scatter(mc[:, i], mc[:, j], s=1, c="tab:red", marker="s")
    names = "xyz"
    ax.set_xlabel(f"{names[i]} (mm, femoral MR frame)")
    ax.set_ylabel(f"{names[j]} (mm)")
    ax.set_aspect("equal")
    ax.legend(markerscale=12, fontsize=8, loc="best")
    return ax


# ------------------------------------------------------------------------------ the study step
#: Parameters of Aim 2 (:func:`build`, :func:`study_tables`): model building (02) and validation (03).
DEFAULTS = {"specimens": [1, 2], "methods": ["ray", "seed"], "positions": None, "trial": "first",
            "convergence_specimen": 1, "convergence_position": "15_neutral",
            "convergence_edges_mm": list(CONVERGENCE_EDGES_MM), "max_depth_mm": 10.0}


def study_tables(tables: dict, raw_dir=RAW, params=None) -> StudyTables:
    """Aim 2's tables (02_* and/or 03_*) with the parameters that made them and the specimen
    folders as inputs; save them with :meth:`StudyTables.save` (numbers rounded to 6 decimals).

    Examples
    --------
    >>> from pfdea.synth.example import example_raw_dir
    >>> st = study_tables({"03_demo": pd.DataFrame({"a": [1.0]})}, example_raw_dir(), {"specimens": [1]})
    >>> st.parameters["max_depth_mm"], st.parameters["material"]["E"]
    (10.0, 1.0)
    """
    p = merge_parameters(DEFAULTS, params, "validation.study_tables")
    if p["positions"] is None:
        p["positions"] = validation_positions()
    p = {**p, "material": {"E": BASE_MATERIAL.E, "nu": BASE_MATERIAL.nu, "law": BASE_MATERIAL.law}}
    inputs = [specimen_dir(raw_dir, s) for s in p["specimens"]]
    return StudyTables("02_03_aim2", as_dataframes(tables), p, inputs, decimals=6)


def build(raw_dir=RAW, params=None) -> StudyTables:
    """Every table of notebooks 02 and 03 (``02_*``, ``03_*``) as :class:`~pfdea.aims.tables.StudyTables`.

    Examples
    --------
    >>> from pfdea.synth.example import example_raw_dir
    >>> st = build(example_raw_dir(), {"methods": ["ray"], "positions": ["0_neutral", "15_neutral", "15_ir5"],
    ...                                "convergence_edges_mm": [4.0, 3.0]})
    >>> "03_agreement" in st, "02_mesh_convergence" in st
    (True, True)
    """
    p = merge_parameters(DEFAULTS, params, "validation.build")
    raw_dir = Path(raw_dir)
    specimens, methods = list(p["specimens"]), list(p["methods"])
    models = [load_specimen(specimen_dir(raw_dir, s)) for s in specimens]
    t = {}
    t["02_split_summary"] = pd.concat([split_summary(m).assign(specimen=m.name) for m in models], ignore_index=True)
    t["02_thickness_summary"] = pd.concat([thickness_summary(m).assign(specimen=m.name) for m in models],
                                          ignore_index=True)
    t["02_pose_recovery"] = pd.concat([pose_recovery(m) for m in models], ignore_index=True)
    conv = convergence_study(raw_dir, p["convergence_specimen"], p["convergence_position"],
                             p["convergence_edges_mm"], methods, max_depth_mm=p["max_depth_mm"])
    t["02_mesh_convergence"] = conv
    t["02_convergence_change"] = convergence_change(conv)
    t["02_published_comparison"] = building_published(t["02_convergence_change"], t["02_thickness_summary"])
    table, results, mods = validation_table(raw_dir, specimens, methods, positions=p["positions"],
                                            return_results=True)
    comp = facet_comparison(table)
    t["03_facet_stress"] = table
    t["03_facet_comparison"] = comp
    t["03_lateral_medial"] = lateral_medial(comp)
    t["03_agreement"] = agreement(comp)
    t["03_published_comparison"] = published_agreement(t["03_agreement"])
    t["03_map_comparison"] = map_comparison(results, mods, raw_dir)[0]
    return study_tables(t, raw_dir, p)


def run(raw_dir=RAW, out_dir=PROCESSED, **params) -> dict:
    """:func:`build` then :meth:`StudyTables.save` to ``out_dir``; returns the tables by name."""
    st = build(raw_dir, params)
    st.save(out_dir)
    return dict(st.tables)
