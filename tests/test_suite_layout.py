"""The suite's layout for pytest-xdist (tests/conftest.py): a module that reads the
session's one workflow run shares its worker with the others that do (else the run is
repeated on the other worker), and the longest modules named there exist."""

import re
from pathlib import Path

from conftest import LONGEST_FIRST, SHARED_FIXTURE_GROUPS

TESTS = Path(__file__).parent


def test_modules_reading_the_session_run_share_one_worker():
    readers = {p.stem for p in TESTS.glob("test_*.py")
               if re.search(r"def \w+\([^)]*\btest_run\b", p.read_text())}  # fmt: skip
    assert {"test_workflow", "test_draws"} <= readers, readers  # the search finds them
    assert readers == {m for m, group in SHARED_FIXTURE_GROUPS.items() if group == "test_run"}


def test_the_longest_modules_exist():
    assert all((TESTS / f"{name}.py").exists() for name in LONGEST_FIRST), LONGEST_FIRST
