rule merge:
    """Merge the chains' moment accumulators exactly."""
    input:
        twin=store("twin.zarr"),
        last=[chunk_store(c, CHUNKS[-1]) for c in chain_ids()],
    output:
        posterior=store("posterior.zarr"),
    log:
        f"{RESULTS}/logs/merge.log",
    threads: 1
    resources:
        mem_mb=2000,
        runtime=5,
    conda:
        "../envs/depi.yaml"
    script:
        "../scripts/step.py"


rule forecast:
    """RK4 forecasts from every stored end state, and from the conditional mean."""
    input:
        twin=store("twin.zarr"),
        posterior=store("posterior.zarr"),
        checkpoints=[chunk_store(c, k) for c in chain_ids() for k in CHUNKS],
    output:
        forecast=store("forecast.zarr"),
    log:
        f"{RESULTS}/logs/forecast.log",
    threads: 1
    resources:
        mem_mb=4000,
        runtime=10,
    conda:
        "../envs/depi.yaml"
    script:
        "../scripts/step.py"


rule summarize:
    """moments.zarr over both windows, and summary.json."""
    input:
        unpack(
            lambda w: {
                "twin": store("twin.zarr"),
                "posterior": store("posterior.zarr"),
                "chains": [f"{RESULTS}/chains/chain_{c}/summary.json" for c in chain_ids()],
                "checkpoints": [chunk_store(c, k) for c in chain_ids() for k in CHUNKS],
                **({"forecast": store("forecast.zarr")} if HAS_PREDICTION else {}),
            }
        ),
    output:
        moments=store("moments.zarr"),
        summary=report(
            f"{RESULTS}/summary.json",
            caption="../report/summary.rst",
            category="Summary",
        ),
    log:
        f"{RESULTS}/logs/summarize.log",
    threads: 1
    resources:
        mem_mb=2000,
        runtime=5,
    conda:
        "../envs/depi.yaml"
    script:
        "../scripts/step.py"
