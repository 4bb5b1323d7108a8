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


def test_the_workflow_runs_see_numpy_and_openblas_held_to_avx2():
    """The suite's subprocesses (the workflow runs) inherit tests/pinned.py's settings:
    numpy dispatches no AVX-512 kernels (its targets X86_V4, AVX512_ICL, AVX512_SPR are
    off), and OpenBLAS is given the pinned core, on any x86 CPU."""
    import json
    import subprocess
    import sys

    from pinned import PINNED_KERNELS

    probe = ("import json, numpy; from numpy._core._multiarray_umath import __cpu_features__ as f; "
             "print(json.dumps({'avx512': f.get('X86_V4') or f.get('AVX512_ICL') or f.get('AVX512_SPR'), "
             "'env': __import__('os').environ.get('OPENBLAS_CORETYPE')}))")  # fmt: skip
    out = json.loads(subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True).stdout)
    assert out == {"avx512": False, "env": PINNED_KERNELS["OPENBLAS_CORETYPE"]}


def test_the_warm_up_runs_tiny_configs_that_exist_and_every_tiny_config_is_warmed_or_said_why():
    """tests/warm.py (conftest's pytest_sessionstart) compiles the kernels of the tiny
    configs it names; each exists, and a config/test*.yaml it leaves out is listed with
    the config whose kernels it shares."""
    import warm

    source = (TESTS / "warm.py").read_text()
    named = set(re.findall(r'_steps\("([\w-]+)", tmp\)', source))
    assert {"test", "test-prediction", "test-lorentzian", "test-nakl", "test-landscape"} <= named, named
    root = TESTS.parent / "config"
    assert all((root / f"{name}.yaml").exists() for name in named), named
    tiny = {p.stem for p in root.glob("test*.yaml")}
    assert tiny - named == set(warm.SHARES_KERNELS), (tiny - named, warm.SHARES_KERNELS)
    assert set(warm.SHARES_KERNELS.values()) <= named
