"""Hypothesis profiles: ``ci`` (deterministic) and ``dev`` (random, local database).

``.ci/run`` exports ``HYPOTHESIS_PROFILE=ci``: every CI run draws the same examples
(``derandomize``), reads and writes no example database (a failure found once cannot be
replayed into every later run, nor can a database left in a clone change what CI tests),
has no deadline (numba's first call compiles or loads its cache) and prints the blob that
reproduces a failure.  Locally the default is ``dev``: fresh random examples on every run
and the usual ``.hypothesis/`` database, so exploratory runs keep finding new cases.

Per-test ``@settings(...)`` decorators set only ``max_examples``/``deadline``/health
checks; every other key (``derandomize``, ``database``) comes from the loaded profile.
"""

from __future__ import annotations

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True, database=None, deadline=None,
                          print_blob=True)
settings.register_profile("dev", deadline=None)

PROFILE = os.environ.get("HYPOTHESIS_PROFILE", "dev")
if PROFILE not in ("ci", "dev"):
    raise ValueError(f"HYPOTHESIS_PROFILE = {PROFILE!r}: must be 'ci' or 'dev'")
settings.load_profile(PROFILE)
