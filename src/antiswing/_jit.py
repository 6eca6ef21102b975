"""The one decorator every compiled kernel uses, and where their cache lives.

``error_model="numpy"`` makes a division by zero give inf/NaN instead of raising, so a
singular control law (e.g. eq. 11 at |x| = chi) ends a run with status ``diverged`` rather
than an exception inside the compiled loop.  No ``fastmath``: the single-run, batch and
continuous paths must give bit-identical numbers, which needs strict IEEE semantics.

Numba's on-disk cache (``cache=True``) is keyed on the modification time of the file that
*defines* each function, not of the kernels it calls: after an edit to ``dynamics.py``,
the cached sampled loop of ``engine.py`` would still run the old physics.  So unless the
user sets ``NUMBA_CACHE_DIR``, the cache goes to a folder named after a hash of every
source file of the package (``~/.cache/antiswing/numba-<hash>``, or under
``$XDG_CACHE_HOME``): any change to any kernel starts a fresh cache.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numba
from numba import njit


def _source_hash() -> str:
    h = hashlib.sha256(numba.__version__.encode())
    root = Path(__file__).resolve().parent
    for path in sorted(root.rglob("*.py")):
        h.update(str(path.relative_to(root)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def _configure_cache() -> None:
    if os.environ.get("NUMBA_CACHE_DIR"):
        return  # the user's choice (CI sets it) wins
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    folder = base / "antiswing" / f"numba-{_source_hash()}"
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return  # not writable: numba falls back to its default locations
    numba.config.CACHE_DIR = str(folder)


_configure_cache()


def _defer_numba_blas_probe() -> None:
    """Import ``numba.np.arraymath`` with its BLAS probe reduced to a file check.

    Numba loads every cached function through its target context's ``refresh``, which
    imports ``numba.np.arraymath``; that module's import-time probe ``_check_blas()``
    imports ``scipy.linalg`` (0.2-0.4 s of CPU, two thirds of it scipy's array-API
    layer importing ``numpy.f2py`` and ``numpy.testing``) only to learn whether
    ``scipy.linalg.cython_blas`` exists, for the compile-time choice of a BLAS inner
    product in ``np.convolve``-like functions.  No kernel of this package uses BLAS, and
    every numba function that does calls the real ``ensure_blas()`` (import and integer
    width check) when it compiles; so here the probe only checks that scipy ships the
    module.  Any other numba than the pinned one, or an import already done: nothing
    is changed.
    """
    import importlib.util
    import sys

    if "numba.np.arraymath" in sys.modules:
        return
    try:
        from numba.np import linalg
    except ImportError:  # pragma: no cover - another numba layout
        return
    real = getattr(linalg, "ensure_blas", None)
    if real is None:  # pragma: no cover
        return

    def ships_blas() -> None:
        spec = importlib.util.find_spec("scipy")  # the package, not scipy.linalg
        roots = list(spec.submodule_search_locations or ()) if spec else []
        if not any(any((Path(r) / "linalg").glob("cython_blas*")) for r in roots):
            raise ImportError("scipy.linalg.cython_blas not found")

    linalg.ensure_blas = ships_blas
    try:
        from numba.np import arraymath
    finally:
        linalg.ensure_blas = real
    if getattr(arraymath, "ensure_blas", None) is ships_blas:
        arraymath.ensure_blas = real  # the name it bound at import: the real one again


_defer_numba_blas_probe()

kernel = njit(cache=True, error_model="numpy", nogil=True)

#: The same, for loops over independent samples (``numba.prange``).
parallel_kernel = njit(cache=True, error_model="numpy", nogil=True, parallel=True)
