import os
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

from pinned import pin  # noqa: E402

pin()  # numpy's and OpenBLAS's kernels held to AVX2 (tests/pinned.py), before numpy loads

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from depi.config import TwinConfig  # noqa: E402
from depi.models import get_model  # noqa: E402
from depi.problem import Observations, Problem  # noqa: E402

TWIN_SETTINGS = ("dt", "m", "m_pred", "spinup_steps", "sigma", "observed", "obs_stride", "seed", "obs_until", "x0",
                 "inputs")


def twin_settings(**overrides) -> dict:
    """make_twin's settings: the paper's twin (depi.config.TwinConfig()) but ``overrides``."""
    paper = TwinConfig()
    return {name: getattr(paper, name) for name in TWIN_SETTINGS} | overrides


def random_problem(model_name, D, m, seed, measurement="gaussian", Rm=8.0, Rf=100.0, frac=0.5):
    """Random observations of a random subset of (n, a) (at least one)."""
    rng = np.random.default_rng(seed)
    model = get_model(model_name)
    scale = 3.0 if model_name == "lorenz96" else 1.0
    y = rng.normal(0.0, scale, size=(m + 1, D))
    mask = rng.random((m + 1, D)) < frac
    mask[0, 0] = True
    return Problem(model, Observations(y, mask, 0.05), Rm=Rm, Rf=Rf, measurement=measurement)


#: Modules whose tests share one session fixture: a worker of pytest-xdist runs them all.
SHARED_FIXTURE_GROUPS = {"test_workflow": "test_run", "test_draws": "test_run"}

#: The longest modules (minutes each, mostly workflow runs and waiting on Slurm and on
#: killed runs), handed out to the workers first so that no long module starts last.
LONGEST_FIRST = ("test_slurm", "test_workflow", "test_faults", "test_gaussian_posterior", "test_chunks",
                 "test_user_model")  # fmt: skip


def pytest_sessionstart(session):
    """The whole suite (``python -m pytest``, the testpaths): first compile its kernels into
    Numba's cache, once, in two processes side by side (tests/warm.py), before the
    workers start; else each worker and each of its workflow runs' parallel jobs would
    compile the same kernels at the same time on a fresh checkout. Not in the workers,
    not for a chosen module or test (its kernels compile where they are used), not with
    DEPI_WARM=0. A failing warm-up stops the suite with its output."""
    config = session.config
    if hasattr(config, "workerinput") or os.environ.get("DEPI_WARM", "1") == "0":
        return
    if config.args_source != pytest.Config.ArgsSource.TESTPATHS:
        return
    from warm import GROUPS

    t0 = time.perf_counter()
    script = str(Path(__file__).parent / "warm.py")
    procs = {group: subprocess.Popen([sys.executable, script, group], stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True) for group in GROUPS}  # fmt: skip
    outputs = {group: proc.communicate()[0] for group, proc in procs.items()}
    failed = [group for group, proc in procs.items() if proc.returncode != 0]
    if failed:
        raise pytest.UsageError(f"tests/warm.py {failed[0]} failed:\n{outputs[failed[0]][-4000:]}")
    reporter = config.pluginmanager.get_plugin("terminalreporter")
    if reporter is not None:
        lines = "; ".join(out.strip().splitlines()[-1] for out in outputs.values())
        reporter.write_line(f"kernels compiled into Numba's cache in {time.perf_counter() - t0:.0f} s ({lines})")


def pytest_collection_modifyitems(config, items):
    """Under pytest-xdist (``-n 2 --dist loadgroup``, pyproject.toml's addopts): every
    module is one unit of work, so its module-scoped fixtures (a workflow run, a Slurm
    cluster) are built once, on one worker; modules reading the session's ``test_run``
    share a unit; the longest units go first."""

    def module(item):
        return item.path.stem

    for item in items:
        item.add_marker(pytest.mark.xdist_group(SHARED_FIXTURE_GROUPS.get(module(item), module(item))))
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(module(item), len(rank)))  # stable: file order otherwise


@pytest.fixture
def make_problem():
    return random_problem


@pytest.fixture(scope="session")
def test_run(tmp_path_factory):
    """config/test.yaml through the workflow, once per session (tests/test_workflow.py and
    tests/test_draws.py read it): (results/test, the seconds the run took)."""
    from run_workflow import ROOT, snakemake

    workdir = tmp_path_factory.mktemp("wf")
    t0 = time.perf_counter()
    snakemake(workdir, "--cores", "2", "--configfile", str(ROOT / "config/test.yaml"))
    return workdir / "results" / "test", time.perf_counter() - t0
