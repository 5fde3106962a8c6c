"""Session set-up shared by the tests, the doctests and the notebooks (one pytest run may hold all three).

The example phantom (:mod:`pfdea.synth.example`) is written once per run, into a fresh folder that
every worker process of this run shares (``$PFDEA_EXAMPLE_CACHE``), and removed at the end.
"""
import os
import shutil
import tempfile

from pfdea.synth.example import SHARED_CACHE_VARIABLE


def pytest_configure(config):
    # Only the controlling process makes the folder; xdist workers and notebook kernels inherit the variable.
    if hasattr(config, "workerinput") or os.environ.get(SHARED_CACHE_VARIABLE):
        return
    folder = tempfile.mkdtemp(prefix="pfdea-example-run-")
    os.environ[SHARED_CACHE_VARIABLE] = folder

    def remove():
        shutil.rmtree(folder, ignore_errors=True)
        os.environ.pop(SHARED_CACHE_VARIABLE, None)

    config.add_cleanup(remove)
