"""The Hypothesis profile of tests/conftest.py reaches the decorated tests."""

from __future__ import annotations

import os

from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import PROFILE


@settings(max_examples=5, deadline=None)  # the same kind of decorator the suite uses
@given(st.integers())
def _probe(_):
    pass


def test_profile_is_selected_by_the_environment():
    assert PROFILE == os.environ.get("HYPOTHESIS_PROFILE", "dev")
    active = settings()
    if PROFILE == "ci":
        assert active.derandomize is True
        assert active.database is None
        assert active.print_blob is True
    else:
        assert active.derandomize is False
        assert active.database is not None
    assert active.deadline is None


def test_per_test_settings_keep_the_profile_keys():
    # a decorator that sets only max_examples/deadline inherits derandomize and database
    # from the loaded profile (it is built after conftest.py loaded it)
    s = _probe._hypothesis_internal_use_settings
    assert s.max_examples == 5
    assert s.derandomize == (PROFILE == "ci")
    assert (s.database is None) == (PROFILE == "ci")
