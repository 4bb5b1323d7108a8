"""``depi run``: the whole twin experiment of a config, resumable, on this machine.

    depi run [--config config/config.yaml] [--results results] [--jobs 2]

Chains run as parallel processes. Every chunk is a complete checkpoint under
``results/<experiment>/chains/``; running the same command again after an interruption
skips finished chunks and continues from the last one.
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from depi import config as config_mod
from depi import experiment, storage

log = logging.getLogger("depi")


def _setup_logging(path: Path | None = None) -> None:
    handlers = [logging.StreamHandler(sys.stderr)]
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        handlers.append(logging.FileHandler(path))
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s", handlers=handlers, force=True)


def _chain_job(args):
    config_path, root, chain = args
    _setup_logging(root / "logs" / f"chain_{chain:02d}.log")
    return experiment.run_chain(config_mod.load(config_path), root, chain)


def run(config_path: Path, results: Path, jobs: int) -> dict:
    cfg = config_mod.load(config_path)
    root = results / cfg.experiment
    _setup_logging(root / "logs" / "run.log")
    t0 = time.perf_counter()
    try:
        storage.load_twin(root / "twin.zarr")
        log.info("twin data: complete, skipped")
    except storage.IncompleteStoreError:
        experiment.generate_twin(cfg, root / "twin.zarr")
    log.info("%s: %d chains x %d sweeps (%d burn-in + %d recorded in %d chunks), %d jobs", cfg.experiment,
             cfg.run.chains, cfg.total_sweeps, cfg.sampler.burnin_sweeps, cfg.run.record_sweeps, cfg.run.chunks,
             jobs)  # fmt: skip
    tasks = [(config_path, root, c) for c in range(cfg.run.chains)]
    if jobs > 1:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            chains = list(pool.map(_chain_job, tasks))
        _setup_logging(root / "logs" / "run.log")
    else:
        chains = [experiment.run_chain(cfg, root, c) for c in range(cfg.run.chains)]
    summary = experiment.reduce(cfg, root, chains, time.perf_counter() - t0)
    figures(cfg, root)
    log.info("summary: %s", {k: v for k, v in summary.items() if not isinstance(v, list)})
    return summary


def figures(cfg, root: Path, components=(0, 19)) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from depi.plots import component_figure

    moments = storage.load_moments(root / "moments.zarr")
    twin = storage.load_twin(root / "twin.zarr")
    (root / "figures").mkdir(exist_ok=True)
    for a in components:
        if a < twin.obs.D:
            fig = component_figure(moments, twin, a)
            fig.savefig(root / "figures" / f"x{a:02d}.png", dpi=110)
            plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="depi", description="Path-integral state and parameter estimation.")
    sub = ap.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run (or resume) the twin experiment of a config")
    r.add_argument("--config", type=Path, default=Path("config/config.yaml"))
    r.add_argument("--results", type=Path, default=Path("results"))
    r.add_argument("--jobs", type=int, default=2, help="chains run in parallel (default 2)")
    args = ap.parse_args(argv)
    try:
        run(args.config, args.results, max(1, args.jobs))
    except ValueError as exc:
        print(f"depi: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
