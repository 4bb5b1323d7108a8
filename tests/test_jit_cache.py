"""Kernels compile once per model and load from Numba's cache in a second process."""

import json
import subprocess
import sys
import textwrap

from conftest import random_problem

from depi.sampler import SamplerSettings, init_state, sample

PROBE = textwrap.dedent(
    """
    import json, sys
    sys.path.insert(0, {tests!r})
    from conftest import random_problem
    from depi.sampler import SamplerSettings, init_state, sample
    problem = random_problem("lorenz96", 5, 4, 0)
    cfg = SamplerSettings(anneal_sweeps=3, settle_sweeps=3)
    sample(problem, cfg, init_state(problem, cfg, 0), 10)
    k = problem.model.kernels.metropolis_run
    print(json.dumps({{"hits": sum(k.stats.cache_hits.values()), "misses": sum(k.stats.cache_misses.values())}}))
    """
)


def test_second_process_loads_from_cache(tmp_path):
    tests = str(__import__("pathlib").Path(__file__).parent)
    runs = []
    for _ in range(2):
        out = subprocess.run([sys.executable, "-c", PROBE.format(tests=tests)], capture_output=True, text=True,
                             check=True)  # fmt: skip
        runs.append(json.loads(out.stdout.strip().splitlines()[-1]))
    assert runs[1] == {"hits": 1, "misses": 0}, runs


def test_one_signature_after_repeated_calls():
    problem = random_problem("lorenz96", 6, 5, 1)
    cfg = SamplerSettings(anneal_sweeps=4, settle_sweeps=4)
    state = init_state(problem, cfg, 0)
    for n in (1, 3, 10):
        sample(problem, cfg, state, n)
    assert len(problem.model.kernels.metropolis_run.signatures) == 1



def test_the_cache_tag_covers_every_template_module(monkeypatch):
    """Numba's cache checks only a function's own file, so the specialised kernels' tag
    hashes every module they are compiled from (depi._jit.kernel_sources_digest): an edit
    to any template module, or to the moment accumulators they call, compiles afresh."""
    from pathlib import Path

    from depi import _jit, moments
    from depi.kernels import TEMPLATES
    from depi.models import linear

    files = set(_jit.kernel_source_files())
    for module, _ in TEMPLATES:
        assert Path(module.__file__).resolve() in files, module.__name__
    assert Path(moments.__file__).resolve() in files
    tag = _jit.source_tag("linear", linear)
    digest = _jit.kernel_sources_digest()
    monkeypatch.setattr(_jit, "kernel_sources_digest", lambda: digest + b"an edited kernel")
    assert _jit.source_tag("linear", linear) != tag
