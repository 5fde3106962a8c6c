"""Run the stored notebooks and the doctests under other arithmetic paths of this machine (issue 28).

For each forced setting of pfdea.arithmetic.CHECK_SETTINGS that this CPU can run (an AVX2 machine
without AVX-512, OpenBLAS's Sandybridge kernel on one thread, numpy's baseline kernels with
OpenBLAS's Nehalem kernel), nbval executes every notebook and compares it with its stored outputs,
and the doctests run: a printed number that depends on the CPU fails here, on this machine, before
it reaches another.  The phantom inputs are not regenerated (they are written under one fixed
arithmetic; tests/test_portability.py checks their bytes).  `make check-portability`; CI runs it
after `make test`.
"""
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pfdea.arithmetic import CHECK_SETTINGS, check_settings  # noqa: E402

PYTEST = [sys.executable, "-m", "pytest", "notebooks", "pfdea", "--doctest-modules", "--nbval",
          "--nbval-current-env", "--nbval-sanitize-with", "tests/nbval_sanitize.cfg", "-q", "-p", "no:cacheprovider",
          "-n", os.environ.get("PFDEA_CHECK_WORKERS", "2"), "--dist", "loadfile"]


def main() -> int:
    runnable = check_settings()
    for name in sorted(set(CHECK_SETTINGS) - set(runnable)):
        print(f"check-portability: {name} skipped (this CPU lacks {CHECK_SETTINGS[name]['needs']})")
    if not runnable:
        print("check-portability: no forced setting runs on this machine (x86-64 only); nothing checked")
        return 0
    failed = []
    for name, setting in runnable.items():
        env = {**os.environ, **setting["env"]}
        t0 = time.perf_counter()
        print(f"check-portability: {name}: {setting['what']} ({' '.join(f'{k}={v}' for k, v in setting['env'].items())})",
              flush=True)
        rc = subprocess.run(PYTEST, cwd=ROOT, env=env).returncode
        print(f"check-portability: {name}: {'passed' if rc == 0 else 'FAILED'} in {time.perf_counter() - t0:.0f} s",
              flush=True)
        if rc:
            failed.append(name)
    if failed:
        print(f"check-portability: stored outputs depend on the arithmetic under {', '.join(failed)}")
        return 1
    print(f"check-portability: every stored output and doctest holds under {', '.join(runnable)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
