"""Shared fixtures."""
import pytest


@pytest.fixture(scope="session")
def phantom_raw_2mm(tmp_path_factory):
    """A raw-data folder holding phantom specimen 1 at a 2 mm edge (written once per test session)."""
    from pfdea.phantom import write_specimens

    out = tmp_path_factory.mktemp("raw_2mm")
    write_specimens(out, numbers=(1,), edge_mm=2.0)
    return out
