"""Which floating-point arithmetic a process uses, and how to fix it for generated data.

numpy picks its transcendental kernels (``exp``, ``log``, ``power``, ``arctan2``, ...) by the CPU it
runs on (AVX-512 machines use SVML, others do not), and OpenBLAS picks its matrix kernels the same
way.  The results differ in the last bits.  For most of pfdea that does not matter: the study's steps
were checked to give the printed digits under every forced setting of :data:`CHECK_SETTINGS`
(``make check-portability``).  It does matter for the phantom generator: its loops are resampled
to ``ceil(length / edge)`` points and stitched by sorting loop parameters, and a last-bit change
there changes a mesh's topology, which every downstream number inherits (docs/architecture.md,
"Portable numbers").

So ``pfdea phantom`` writes its files under one fixed arithmetic (:func:`fixed_env`): numpy's
baseline kernels only (no CPU dispatch), OpenBLAS's generic kernel for the architecture, one
thread.  On every x86-64 CPU with FMA (every Intel CPU since Haswell, every AMD CPU since Zen) under
the same C library, it writes byte-identical files; ``tests/test_portability.py`` compares them
with the SHA-256 recorded when the notebooks' outputs were stored and names any file that differs.

Examples
--------
>>> from pfdea.arithmetic import fixed_env, FIXED_MARK
>>> env = fixed_env({})
>>> env[FIXED_MARK], env["OPENBLAS_NUM_THREADS"]
('1', '1')
"""
from __future__ import annotations

import os
import platform

__all__ = ["FIXED_MARK", "fixed_env", "is_fixed", "dispatched_features", "CHECK_SETTINGS", "check_settings"]

#: Environment variable set in a process that runs under :func:`fixed_env`.
FIXED_MARK = "PFDEA_FIXED_ARITHMETIC"

#: OpenBLAS's generic kernel per machine (``OPENBLAS_CORETYPE``): one that every CPU of the
#: architecture that numpy's baseline supports can run.
_GENERIC_BLAS = {"x86_64": "Nehalem", "amd64": "Nehalem", "aarch64": "ARMV8", "arm64": "ARMV8"}


def dispatched_features() -> list[str]:
    """numpy's CPU features above its baseline (those ``NPY_DISABLE_CPU_FEATURES`` can turn off).

    Examples
    --------
    >>> from pfdea.arithmetic import dispatched_features
    >>> isinstance(dispatched_features(), list)
    True
    """
    try:
        from numpy._core._multiarray_umath import __cpu_baseline__, __cpu_dispatch__
    except ImportError:  # pragma: no cover - another numpy layout
        return []
    return [f for f in __cpu_dispatch__ if f not in __cpu_baseline__]


def fixed_env(base=None) -> dict:
    """``base`` (default ``os.environ``) with the fixed arithmetic of generated data set.

    numpy's dispatched kernels are turned off (``NPY_DISABLE_CPU_FEATURES``), OpenBLAS runs its
    generic kernel (``OPENBLAS_CORETYPE``) on one thread, OpenMP on one thread, and
    :data:`FIXED_MARK` is set.  The settings act when a process starts: give the result to a
    subprocess (``pfdea phantom`` re-runs itself under it).

    Parameters
    ----------
    base : mapping, optional
        The environment to start from.

    Returns
    -------
    dict
    """
    env = dict(os.environ if base is None else base)
    features = dispatched_features()
    if features:
        env["NPY_DISABLE_CPU_FEATURES"] = " ".join(features)
    else:
        env.pop("NPY_DISABLE_CPU_FEATURES", None)
    blas = _GENERIC_BLAS.get(platform.machine().lower())
    if blas:
        env["OPENBLAS_CORETYPE"] = blas
    env.update(OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", **{FIXED_MARK: "1"})
    return env


def is_fixed() -> bool:
    """Whether this process runs under :func:`fixed_env` (set when it started).

    Examples
    --------
    >>> from pfdea.arithmetic import is_fixed
    >>> isinstance(is_fixed(), bool)
    True
    """
    return os.environ.get(FIXED_MARK) == "1"


def _cpu_flags() -> set[str]:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("flags"):
                    return set(line.split(":", 1)[1].split())
    except OSError:  # pragma: no cover - not Linux
        pass
    return set()


#: The forced arithmetic paths of ``make check-portability``: each changes the last bits of
#: numpy's transcendental functions, of OpenBLAS's products and SVDs, or the thread count of
#: OpenMP (Open3D's ICP) against this machine's default.  ``needs`` names a CPU flag the setting
#: requires (it is skipped, and said so, on a CPU without it).
CHECK_SETTINGS = {
    "avx2-haswell": {"env": {"NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR",
                             "OPENBLAS_CORETYPE": "Haswell"}, "needs": "avx2",
                     "what": "an AVX2 machine without AVX-512 (numpy without SVML, OpenBLAS's Haswell kernel)"},
    "sandybridge-1thread": {"env": {"OPENBLAS_CORETYPE": "Sandybridge", "OMP_NUM_THREADS": "1",
                                    "OPENBLAS_NUM_THREADS": "1"}, "needs": "avx",
                            "what": "OpenBLAS's Sandybridge kernel, one OpenMP/OpenBLAS thread"},
    "nehalem-baseline": {"env": {"NPY_DISABLE_CPU_FEATURES": "X86_V3 X86_V4 AVX512_ICL AVX512_SPR",
                                 "OPENBLAS_CORETYPE": "Nehalem"}, "needs": "sse4_2",
                         "what": "numpy's baseline kernels only, OpenBLAS's Nehalem kernel"},
}


def check_settings() -> dict:
    """The :data:`CHECK_SETTINGS` this machine can run (x86-64 only; empty elsewhere).

    Examples
    --------
    >>> from pfdea.arithmetic import check_settings
    >>> set(check_settings()) <= {"avx2-haswell", "sandybridge-1thread", "nehalem-baseline"}
    True
    """
    if platform.machine().lower() not in ("x86_64", "amd64"):
        return {}
    flags = _cpu_flags()
    return {name: s for name, s in CHECK_SETTINGS.items() if s["needs"] in flags}
