# Config validation and path helpers shared by the rules.
from snakemake.utils import validate

from depi.config import from_dict
from depi.storage import marker

validate(config, "../schemas/config.schema.yaml")
CFG = from_dict(config)  # validates again, into depi's frozen dataclasses

RESULTS = f"results/{CFG.experiment}"
CHAINS = list(range(CFG.run.chains))
CHUNKS = list(range(CFG.run.chunks))
HAS_PREDICTION = CFG.twin.m_pred > 0
COMPONENTS = list(range(CFG.model.D)) if CFG.figures.components == "all" else list(CFG.figures.components)


wildcard_constraints:
    chain=r"\d{2}",
    k=r"\d{4}",
    component=r"\d{2}",
    L=r"\d+",
    Rf=r"[0-9.]+",
    b=r"\d{3}",


def store(name):
    """A zarr store under RESULTS, named by its zarr.json (written last, atomically)."""
    return marker(f"{RESULTS}/{name}")


def anneal_store(chain):
    return store(f"chains/chain_{chain}/anneal.zarr")


def chunk_store(chain, k):
    return store(f"chains/chain_{chain}/chunk_{int(k):04d}.zarr")


def previous_store(wildcards):
    k = int(wildcards.k)
    return anneal_store(wildcards.chain) if k == 0 else chunk_store(wildcards.chain, k - 1)


def chain_stores(wildcards):
    return [anneal_store(wildcards.chain)] + [chunk_store(wildcards.chain, k) for k in CHUNKS]


def chain_ids():
    return [f"{c:02d}" for c in CHAINS]


def recording_output(name):
    """The rerun recording a sampling job writes, when recordings are on; removed once
    merged into the chain's recording (recordings/chain_CC.rrd)."""
    return {"recording": temp(f"{RESULTS}/{name}")} if CFG.recording.enabled else {}


def landscape_batches():
    land = CFG.landscape
    return [f"{RESULTS}/landscape/L{L}_Rf{float(Rf):g}_b{b:03d}.json" for L in land.observed_sets
            for Rf in land.Rf for b in range(land.batches)]  # fmt: skip


def relax_minutes(seconds_per_relaxation=2.0, safety=5.0):
    """About 1-2 s per relaxation at D = 20, m = 80 (benchmarks/bench_relax.py), scaled."""
    land = CFG.landscape
    per_batch = land.starts / land.batches * seconds_per_relaxation * (CFG.twin.m + 1) * CFG.model.D / 1620
    return max(5, int(safety * per_batch / 60) + 5)


def final_outputs():
    if CFG.mode == "landscape":
        return [f"{RESULTS}/landscape.json", f"{RESULTS}/figures/landscape.png"]
    out = [store("moments.zarr"), f"{RESULTS}/summary.json"]
    out += [f"{RESULTS}/figures/x{a:02d}.png" for a in COMPONENTS]
    if CFG.recording.enabled:
        out += [f"{RESULTS}/recordings/chain_{c}.rrd" for c in chain_ids()]
    return out


# Sweep rate measured by benchmarks/bench_sampler.py: about 11,000 sweeps/s for
# (m+1) D = 1620 sites, i.e. about 55 ns per site and sweep.
SECONDS_PER_SITE_SWEEP = 55e-9


def sampling_mem_mb(sweeps, safety=3.0):
    """Python, Numba and zarr (about 500 MB) plus what the job holds: the thinned
    samples, end states and path snapshots of its sweeps, at 8 bytes a value."""
    sites = (CFG.twin.m + 1) * CFG.model.D + 1
    values = sweeps / CFG.sampler.thin * sites + sweeps / CFG.sampler.end_stride * (CFG.model.D + 1)
    if CFG.recording.enabled:
        values += sweeps / CFG.recording.path_every * sites
    return int(500 + safety * 8 * values / 1e6)


def sampling_minutes(sweeps, safety=3.0):
    sites = (CFG.twin.m + 1) * CFG.model.D
    return max(5, int(safety * sweeps * sites * SECONDS_PER_SITE_SWEEP / 60) + 5)
