"""Benchmarks of pfdea.frames and pfdea.registration, printed by ``python -m pfdea.bench``.

* registration-cube poses: error distribution of :func:`pfdea.frames.block_frame` over many
  random poses (10 mm cube, 50 digitised points a face, 0.02 mm noise), against the seed's claim
  of 0.1 mm / 0.1 degree for the method (4.1.1.2);
* MR-to-CT shape matching of the real Lenhart 2015 patella (App. D): a known 4 degree / 3 mm
  motion, 1 mm landmark noise, 0.1 mm surface noise on a re-triangulated CT surface: time and
  pose / surface errors of :func:`pfdea.registration.match_mr_to_ct` for both ICP methods;
* throughput of the per-frame chain and of the JCS angles.
"""
from __future__ import annotations

import time

import numpy as np
import trimesh

from pfdea import frames
from pfdea.errors import InputError
from pfdea.paths import knee_geometry_dir
from pfdea.registration import landmark_transform, match_mr_to_ct

__all__ = ["run", "cube_pose_errors", "patella_case", "load_real_patella"]


def _random_rigid(rng, max_translation_mm=100.0):
    """Uniformly random rotation (normalised Gaussian quaternion) and uniform translation."""
    q = rng.normal(size=4)
    w, x, y, z = q / np.linalg.norm(q)
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    return frames.from_rt(R, rng.uniform(-max_translation_mm, max_translation_mm, 3))


def cube_pose_errors(n_poses: int = 1000, noise_mm: float = 0.02, n_per_face: int = 50,
                     edge_mm: float = 10.0, seed: int = 0) -> dict:
    """Errors of registration-cube frames over ``n_poses`` random pose pairs.

    For each pair of true poses A, B the cube faces are digitised with noise in both, the frames
    fitted with :func:`pfdea.frames.block_frame`, and compared with the truth.

    Returns
    -------
    dict of (n_poses,) arrays
        ``corner_mm`` (corner error of pose A), ``axes_deg`` (rotation error of frame A),
        ``motion_deg`` (rotation error of the motion A -> B) and ``motion_mm`` (largest
        displacement error of the 8 cube vertices under the estimated motion A -> B).

    Examples
    --------
    >>> e = cube_pose_errors(n_poses=20, seed=1)
    >>> bool(e["corner_mm"].max() < 0.05 and e["motion_deg"].max() < 0.35)
    True
    """
    rng = np.random.default_rng(seed)
    vertices = edge_mm * np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], float)
    out = {k: np.empty(n_poses) for k in ("corner_mm", "axes_deg", "motion_deg", "motion_mm")}
    for n in range(n_poses):
        A, B = _random_rigid(rng), _random_rigid(rng)
        TA, TB = (frames.block_frame(*frames.digitized_cube_faces(
            T, edge_mm=edge_mm, n_per_face=n_per_face, noise_mm=noise_mm,
            seed=int(rng.integers(2**31)))) for T in (A, B))
        out["corner_mm"][n] = np.linalg.norm(TA[:3, 3] - A[:3, 3])
        out["axes_deg"][n] = frames.rotation_angle_deg(frames.invert(A) @ TA)
        move_true, move_est = B @ frames.invert(A), TB @ frames.invert(TA)
        out["motion_deg"][n] = frames.rotation_angle_deg(frames.invert(move_true) @ move_est)
        cube = frames.apply(A, vertices)
        out["motion_mm"][n] = np.linalg.norm(frames.apply(move_est, cube) - frames.apply(move_true, cube),
                                             axis=1).max()
    return out


def load_real_patella() -> trimesh.Trimesh:
    """The Lenhart 2015 right patella bone in mm (shipped with pfdea)."""
    from pfdea.mesh import load

    return load(knee_geometry_dir() / "lenhart2015-R-patella-bone.stl", units="m")


def patella_case(mesh: trimesh.Trimesh, rotation_deg: float = 4.0, translation_mm: float = 3.0,
                 surface_noise_mm: float = 0.1, landmark_noise_mm: float = 1.0,
                 seed: int = 0) -> dict:
    """A synthetic MR/CT pair of one bone with a known ``T_ct_mr``.

    The CT surface is the MR one subdivided (a different triangulation), given Gaussian noise
    of SD ``surface_noise_mm`` along the vertex normals and moved by ``T_ct_mr`` (a rotation of
    ``rotation_deg`` about a random axis through the origin and a translation of
    ``translation_mm`` in a random direction). Six landmarks are the extreme MR vertices along
    the principal axes; their CT copies get isotropic noise of SD ``landmark_noise_mm``.

    Returns
    -------
    dict
        ``mr`` and ``ct`` meshes, ``T_ct_mr`` (truth), ``landmarks_mr`` and ``landmarks_ct``
        (dicts name -> point).

    Examples
    --------
    >>> import trimesh
    >>> bone = trimesh.creation.icosphere(subdivisions=2, radius=10.0)
    >>> case = patella_case(bone, seed=1)
    >>> round(frames.rotation_angle_deg(case["T_ct_mr"]), 6), len(case["landmarks_ct"])
    (4.0, 6)
    """
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise InputError("patella_case(mesh): expected a non-empty trimesh.Trimesh")
    rng = np.random.default_rng(seed)
    T = frames.rotation(rng.normal(size=3), rotation_deg)
    direction = rng.normal(size=3)
    T[:3, 3] = translation_mm * direction / np.linalg.norm(direction)
    fine = mesh.subdivide()
    noisy = fine.vertices + rng.normal(0.0, surface_noise_mm, (len(fine.vertices), 1)) * fine.vertex_normals
    ct = trimesh.Trimesh(frames.apply(T, noisy), fine.faces, process=False)
    centred = mesh.vertices - mesh.vertices.mean(axis=0)
    _, _, axes = np.linalg.svd(centred, full_matrices=False)
    proj = centred @ axes.T
    idx = np.r_[proj.argmin(axis=0), proj.argmax(axis=0)]
    lm_mr = np.asarray(mesh.vertices[idx], dtype=float)
    lm_ct = frames.apply(T, lm_mr) + rng.normal(0.0, landmark_noise_mm, lm_mr.shape)
    names = [f"landmark_{k}" for k in range(len(idx))]
    return {"mr": mesh, "ct": ct, "T_ct_mr": T,
            "landmarks_mr": dict(zip(names, lm_mr)), "landmarks_ct": dict(zip(names, lm_ct))}


def _pose_error(T_est, T_true, vertices):
    """(RMS vertex displacement in mm, rotation error in degrees) between two poses of a body."""
    disp = np.linalg.norm(frames.apply(T_est, vertices) - frames.apply(T_true, vertices), axis=1)
    return float(np.sqrt(np.mean(disp**2))), frames.rotation_angle_deg(frames.invert(T_true) @ T_est)


def _summary(a):
    return f"median {np.median(a):.4f}, 95% {np.percentile(a, 95):.4f}, max {np.max(a):.4f}"


def run(n_poses: int = 1000, seed: int = 0, print_fn=print) -> dict:
    """Print the kinematics/registration benchmark lines and return the measured numbers.

    Parameters
    ----------
    n_poses : int
        Random cube pose pairs.
    seed : int
    print_fn : callable
        Where the lines go (``print`` by default).

    Returns
    -------
    dict
        Flat name -> value of everything printed.

    Examples
    --------
    >>> res = run(n_poses=10, print_fn=lambda line: None)
    >>> bool(res["cube_corner_mm_max"] < 0.05)
    True
    """
    res = {}
    t0 = time.perf_counter()
    e = cube_pose_errors(n_poses=n_poses, seed=seed)
    dt = time.perf_counter() - t0
    print_fn(f"kinematics: registration cube (10 mm, 50 pts/face, 0.02 mm noise), {n_poses} random "
             f"pose pairs, {1e3 * dt / (2 * n_poses):.2f} ms per block_frame")
    labels = {"corner_mm": "corner error (mm)", "axes_deg": "frame rotation error (deg)",
              "motion_deg": "motion A->B rotation error (deg)",
              "motion_mm": "motion A->B cube-vertex error (mm)"}
    for key, label in labels.items():
        print_fn(f"kinematics:   {label}: {_summary(e[key])}")
        res[f"cube_{key}_median"] = float(np.median(e[key]))
        res[f"cube_{key}_p95"] = float(np.percentile(e[key], 95))
        res[f"cube_{key}_max"] = float(np.max(e[key]))
    within = float(np.mean((e["motion_mm"] <= 0.1) & (e["motion_deg"] <= 0.1)))
    res["cube_fraction_within_seed_claim"] = within
    print_fn(f"kinematics:   motions within the seed's 0.1 mm / 0.1 deg: {100 * within:.1f}%")

    rng = np.random.default_rng(seed)
    lab_ct = np.stack([_random_rigid(rng) for _ in range(10000)])
    t0 = time.perf_counter()
    frames.chain(lab_ct, lab_ct[0])
    res["chain_us_per_frame"] = 1e6 * (time.perf_counter() - t0) / len(lab_ct)
    t0 = time.perf_counter()
    for k in range(200):
        frames.joint_angles(lab_ct[k], lab_ct[k + 1], "PF", "R")
    res["joint_angles_us_per_call"] = 1e6 * (time.perf_counter() - t0) / 200
    print_fn(f"kinematics: chain T_lab_ct @ T_ct_mr {res['chain_us_per_frame']:.2f} us/frame "
             f"(10000 frames); joint_angles {res['joint_angles_us_per_call']:.0f} us/call")

    mesh = load_real_patella()
    case = patella_case(mesh, seed=seed)
    init = landmark_transform(np.array(list(case["landmarks_mr"].values())),
                              np.array(list(case["landmarks_ct"].values())))
    mm0, deg0 = _pose_error(init, case["T_ct_mr"], mesh.vertices)
    print_fn(f"kinematics: real patella ({len(mesh.faces)} faces; CT {len(case['ct'].faces)} faces, "
             f"0.1 mm noise), true motion 4 deg / 3 mm; landmark start {mm0:.3f} mm RMS, {deg0:.3f} deg")
    res.update(icp_start_mm=mm0, icp_start_deg=deg0)
    for method in ("point_to_plane", "point_to_point"):
        t0 = time.perf_counter()
        reg = match_mr_to_ct(case["mr"], case["ct"], case["landmarks_mr"], case["landmarks_ct"],
                             method=method)
        dt = time.perf_counter() - t0
        mm, deg = _pose_error(reg.transform, case["T_ct_mr"], mesh.vertices)
        print_fn(f"kinematics:   ICP {method}: {dt:.2f} s (incl. error evaluation), pose error "
                 f"{mm:.4f} mm RMS, {deg:.4f} deg; surface error mean {reg.mean_error_mm:.4f} / "
                 f"RMS {reg.rms_error_mm:.4f} mm, fitness {reg.fitness:.4f}, {reg.n_points} points")
        res.update({f"icp_{method}_s": dt, f"icp_{method}_mm": mm, f"icp_{method}_deg": deg,
                    f"icp_{method}_mean_error_mm": reg.mean_error_mm,
                    f"icp_{method}_rms_error_mm": reg.rms_error_mm})
    return res


if __name__ == "__main__":  # pragma: no cover
    run()
