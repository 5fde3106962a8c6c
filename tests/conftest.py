"""Shared fixtures."""
import pytest


@pytest.fixture(scope="session")
def phantom_raw_2mm():
    """A raw-data folder holding phantom specimen 1 at a 2 mm edge, no convergence meshes (written once
    per run and shared by the worker processes; read-only)."""
    from pfdea.synth.example import phantom_raw_dir

    return phantom_raw_dir(2.0, numbers=(1,), convergence_edges=())


@pytest.fixture(scope="session")
def lenhart():
    """The shipped Lenhart 2015 knee: (patella, femur, T_femur_patella_native) (pfdea.testing.lenhart_knee)."""
    from pfdea import testing

    return testing.lenhart_knee()


def random_rigid(rng, max_translation=50.0):
    """A random rigid 4x4 transform (uniform rotation, translation within +/- max_translation mm).

    Built with scipy's Rotation, independently of pfdea.frames, so tests can check frames with it.
    """
    import numpy as np
    from scipy.spatial.transform import Rotation

    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=rng).as_matrix()
    T[:3, 3] = rng.uniform(-max_translation, max_translation, 3)
    return T
