"""Fault injection: what a careful user does to a run (edits the config, damages files,
starts two runs, kills runs, fills the disk) and what depi must do about it: refuse,
naming the file, the key and the value, or resume bit-identically. Never a wrong
number with exit code 0.

The workflow cases share one finished tiny experiment (``base``) and work on copies of
it (mtimes kept, so Snakemake sees a finished run).
"""

import contextlib
import fcntl
import json
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from compare import assert_same_stores, assert_same_summary

from depi import storage
from depi.moments import Moments

ROOT = Path(__file__).resolve().parents[1]
SNAKEMAKE = [sys.executable, "-m", "snakemake", "--snakefile", str(ROOT / "Snakefile"), "--workflow-profile",
             str(ROOT / "workflow/profiles/default")]  # fmt: skip
EXPERIMENT = "faults"
CONFIG = {  # over config/config.yaml: the default kernel and burn-in, tiny
    "experiment": EXPERIMENT,
    "sampler": {"relax_starts": 1, "relax_ladder": 2, "relax_transitions": 5, "hmc_warmup": 50, "thin": 5,
                "end_stride": 5},
    "run": {"record_sweeps": 600, "chunks": 3, "chains": 2},
    "twin": {"m_pred": 4},
    "recording": {"enabled": True, "path_every": 20, "moments_every": 100},
    "figures": {"components": [0]},
}  # fmt: skip
AS_ROOT = os.geteuid() == 0
CI = os.environ.get("CI") == "true"


def write_config(path: Path, **changes) -> Path:
    cfg = json.loads(json.dumps(CONFIG))
    for dotted, value in changes.items():
        section, key = dotted.split("__")
        cfg.setdefault(section, {})[key] = value
    path.write_text(yaml.safe_dump(cfg))
    return path


def snakemake(workdir: Path, config: Path, *args, check=True, timeout=900):
    out = subprocess.run([*SNAKEMAKE, "--directory", str(workdir), "--cores", "2", "--configfile", str(config),
                          *args], cwd=ROOT, capture_output=True, text=True, timeout=timeout)  # fmt: skip
    if check and out.returncode != 0:
        raise AssertionError(f"snakemake failed ({out.returncode}):\n{out.stdout[-3000:]}\n{out.stderr[-5000:]}")
    return out


def results(workdir: Path) -> Path:
    return workdir / "results" / EXPERIMENT


def checkpoint_mtimes(workdir: Path) -> dict:
    return {p: p.stat().st_mtime_ns for p in results(workdir).glob("chains/*/*.zarr/zarr.json")}


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    """A finished run of the tiny experiment, and the seconds it took."""
    root = tmp_path_factory.mktemp("faults")
    config = write_config(root / "faults.yaml")
    t0 = time.perf_counter()
    snakemake(root / "base", config)
    return root / "base", config, time.perf_counter() - t0


@pytest.fixture
def copy(base, tmp_path):
    """A copy of the finished run (its mtimes and Snakemake's metadata kept)."""
    src, config, _ = base
    dst = tmp_path / "run"
    shutil.copytree(src, dst, symlinks=True)
    return dst, config


# Config edits -------------------------------------------------------------------------------
def test_config_edit_then_rerun_is_refused_before_any_job(copy, tmp_path):
    run, _ = copy
    before = checkpoint_mtimes(run)
    (results(run) / "summary.json").unlink()
    edited = write_config(tmp_path / "edited.yaml", action__Rf=50.0)
    out = snakemake(run, edited, check=False)
    text = out.stdout + out.stderr
    assert out.returncode != 0
    assert "action.Rf: 100.0 then, 50.0 now" in text and "new experiment name" in text, text[-3000:]
    assert checkpoint_mtimes(run) == before and not (results(run) / "summary.json").exists()
    # The dry run refuses too.
    assert snakemake(run, edited, "-n", check=False).returncode != 0


def test_raised_chains_after_an_edit_never_merge_mixed_chains(copy, tmp_path):
    """More chains after an edit: refused at start; with the record of the last run
    deleted, the new chain is sampled under the new config, but merge refuses the old
    ones by name and key instead of mixing them."""
    run, _ = copy
    edited = write_config(tmp_path / "edited.yaml", action__Rf=50.0, run__chains=3)
    out = snakemake(run, edited, check=False)
    assert out.returncode != 0 and "action.Rf: 100.0 then, 50.0 now" in out.stdout + out.stderr
    (results(run) / "config.yaml").unlink()  # the first guard gone: the stores' fingerprints remain
    out = snakemake(run, edited, check=False)
    text = out.stdout + out.stderr
    assert out.returncode != 0
    # Whichever job reads chain 0's old stores first refuses (merge reads its last chunk, draws every chunk from
    # the first; their order is Snakemake's): by the store's name and the changed key either way.
    refused = r"chain_00/chunk_000\d\.zarr: written under a different configuration \(action\.Rf changed"
    assert re.search(refused, text), text[-4000:]
    assert "100.0 in the store, 50.0 expected" in text
    summary = json.loads((results(run) / "summary.json").read_text())
    assert summary["chains"] == 2 and summary["config"]["action"]["Rf"] == 100.0  # the old result stands


def test_raised_chains_only_run_the_new_chain(copy, base):
    run, _ = copy
    before = checkpoint_mtimes(run)
    recordings = {p: p.stat().st_mtime_ns for p in results(run).glob("recordings/*.rrd")}
    more = write_config(run.parent / "more.yaml", run__chains=3)
    out = snakemake(run, more)
    assert "chain_02" in out.stdout + out.stderr
    for p, mtime in before.items():
        assert p.stat().st_mtime_ns == mtime, f"{p} was recomputed"
    for p, mtime in recordings.items():
        assert p.stat().st_mtime_ns == mtime, f"{p} was rebuilt"
    summary = json.loads((results(run) / "summary.json").read_text())
    assert summary["chains"] == 3 and len(summary["per_chain"]) == 3
    # Lowering it again would leave a merge of 3 chains standing: refused, with the way out.
    out = snakemake(run, write_config(run.parent / "fewer.yaml", run__chains=2), check=False)
    assert out.returncode != 0 and "run.chains: 3 then, 2 now" in out.stdout + out.stderr


def test_deleting_or_touching_downstream_outputs_never_resamples(copy, base):
    run, config = copy
    before = checkpoint_mtimes(run)
    r = results(run)
    for p in ("summary.json", "figures/x00.png", "recordings/chain_01.rrd"):
        (r / p).unlink()
    shutil.rmtree(r / "posterior.zarr")
    os.utime(r / "chains/chain_00/summary.json")
    dry = snakemake(run, config, "-n").stdout
    for rule in ("anneal", "chunk", "twin"):
        assert f"rule {rule}:" not in dry, dry[-3000:]
    snakemake(run, config)
    assert checkpoint_mtimes(run) == before
    assert_same_stores(base[0] / "results", run / "results")
    assert_same_summary(results(base[0]) / "summary.json", r / "summary.json")
    assert (r / "recordings/chain_01.rrd").stat().st_size > 10_000


# Damaged stores ------------------------------------------------------------------------------
def _force_merge(run, config):
    return snakemake(run, config, "--forcerun", "merge", check=False)


@pytest.mark.parametrize("damage", ["missing", "truncated"])
def test_damaged_array_file_is_refused_by_merge(copy, damage):
    run, config = copy
    store = results(run) / "chains/chain_01/chunk_0002.zarr"
    f = store / "moments_mean/c/0"
    if damage == "missing":
        f.unlink()
    else:
        f.write_bytes(f.read_bytes()[: f.stat().st_size // 2])
    out = _force_merge(run, config)
    text = out.stdout + out.stderr
    assert out.returncode != 0
    assert f"chains/chain_01/chunk_0002.zarr: moments_mean/c/0: {'missing' if damage == 'missing' else ''}" in text
    assert "delete it and run again" in text, text[-3000:]
    assert not (results(run) / "posterior.zarr/zarr.json").exists()  # no merged result was left


def _small_store(tmp_path, values=None) -> Path:
    target = tmp_path / "posterior.zarr"
    rng = np.random.default_rng(0)
    v = rng.random((4, 50)) if values is None else values
    storage.save_accumulators(target, Moments(3, *v), 5, 10, ["f"], fingerprint={"seed": 1})
    return target


def _damage_cases(target: Path):
    """(description, damage function) for one store."""
    chunk = target / "mean/c/0"

    def flip():
        data = bytearray(chunk.read_bytes())
        data[len(data) // 2] ^= 0xFF
        chunk.write_bytes(bytes(data))

    def attrs():
        meta = json.loads((target / "zarr.json").read_text())
        meta["attributes"]["count"] += 1
        (target / "zarr.json").write_text(json.dumps(meta))

    def extra():
        (target / "m2/c/7").write_bytes(b"\0" * 16)

    def metadata():
        (target / "m3/zarr.json").write_text("{")

    return {"missing": chunk.unlink, "truncated": lambda: chunk.write_bytes(chunk.read_bytes()[:5]),
            "altered byte": flip, "altered attributes": attrs, "extra file": extra,
            "broken array metadata": metadata}  # fmt: skip


@pytest.mark.parametrize("case", ["missing", "truncated", "altered byte", "altered attributes", "extra file",
                                  "broken array metadata"])  # fmt: skip
def test_every_damage_to_a_store_is_refused_naming_store_and_file(tmp_path, case):
    target = _small_store(tmp_path)
    np.testing.assert_array_equal(storage.load_accumulators(target).mean, Moments(3, *np.random.default_rng(0)
                                  .random((4, 50))).mean)  # fmt: skip
    _damage_cases(target)[case]()
    with pytest.raises(storage.DamagedStoreError, match=str(target)) as err:
        storage.load_accumulators(target)
    expected = {"missing": "mean/c/0: missing", "truncated": "mean/c/0: 5 bytes", "altered byte": "mean/c/0: checksum",
                "altered attributes": "zarr.json: its attributes were altered", "extra file": "m2/c/7: a file that was not",
                "broken array metadata": "m3/zarr.json"}[case]  # fmt: skip
    assert expected in str(err.value)


def test_a_codec_error_while_reading_names_the_store_and_array(tmp_path, monkeypatch):
    target = _small_store(tmp_path)
    group = storage.open_complete(target, "accumulators")

    class Broken:
        def __getitem__(self, key):
            raise RuntimeError("Zstd decompression error")

    monkeypatch.setattr(type(group), "__getitem__", lambda self, name: Broken())
    with pytest.raises(storage.DamagedStoreError, match=rf"{target}: array 'mean': RuntimeError: Zstd"):
        storage.read(group, "mean", target)


def test_a_store_under_another_fingerprint_is_refused_by_key(tmp_path):
    target = _small_store(tmp_path)
    with pytest.raises(ValueError, match=r"posterior.zarr: written under a different configuration \(seed changed: "
                                         r"seed: 1 in the store, 2 expected\)"):  # fmt: skip
        storage.load_accumulators(target, expect={"seed": 2})


# Names -------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["..", ".", ".hidden", "a/b"])
def test_unsafe_experiment_names_write_nothing(tmp_path, name):
    config = tmp_path / "bad.yaml"
    config.write_text(yaml.safe_dump({**CONFIG, "experiment": name}))
    work = tmp_path / "work" / "inner"
    work.mkdir(parents=True)
    out = snakemake(work, config, check=False)
    assert out.returncode != 0 and "experiment" in out.stdout + out.stderr
    assert sorted(p.name for p in work.iterdir()) in ([], [".snakemake"])
    assert list(work.parent.iterdir()) == [work]


def test_a_configfile_without_experiment_is_refused(tmp_path):
    config = tmp_path / "anonymous.yaml"
    config.write_text(yaml.safe_dump({k: v for k, v in CONFIG.items() if k != "experiment"}))
    out = snakemake(tmp_path / "work", config, "-n", check=False)
    assert out.returncode != 0
    assert "sets no experiment name" in out.stdout + out.stderr and "results/paper" in out.stdout + out.stderr


# Writers -------------------------------------------------------------------------------------
def _lock_is_held(path: Path) -> bool:
    if not path.exists():
        return False
    with open(path, "a") as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return True
        fcntl.flock(fh, fcntl.LOCK_UN)
        return False


def test_a_second_concurrent_run_stops_at_once_and_the_first_is_unharmed(base, tmp_path):
    src, config, seconds = base
    work = tmp_path / "run"
    first = subprocess.Popen([*SNAKEMAKE, "--directory", str(work), "--cores", "2", "--configfile", str(config)],
                             cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)  # fmt: skip
    try:
        lock = results(work) / ".depi.lock"
        t0 = time.time()
        while not _lock_is_held(lock):
            assert first.poll() is None and time.time() - t0 < 300, "the first run never took its lock"
            time.sleep(0.1)
        second = snakemake(work, config, check=False)
        text = second.stdout + second.stderr
        assert second.returncode != 0 and "another run of this experiment is in progress" in text, text[-3000:]
        assert f"pid {first.pid}" in text
        assert first.wait(timeout=600) == 0, first.stdout.read()[-3000:]
    finally:
        if first.poll() is None:
            first.kill()
    assert_same_stores(src / "results", work / "results")
    assert_same_summary(results(src) / "summary.json", results(work) / "summary.json")


def test_one_writer_per_store(tmp_path):
    """Nested writers in one process, and a writer in another process, are refused; the
    other process's temporary store survives a sweep while it lives, not after."""
    target = tmp_path / "posterior.zarr"
    with storage.atomic_group(target, "accumulators"):
        with pytest.raises(storage.ConcurrentWriteError, match="already being written by this process"):
            with storage.atomic_group(target, "accumulators"):
                pass
    holder = subprocess.Popen([sys.executable, "-c", textwrap.dedent(f"""
        import time, zarr
        from depi import storage
        with storage.atomic_group({str(target)!r}, "accumulators") as g:
            print("writing", flush=True)
            time.sleep(60)
        """)], stdout=subprocess.PIPE, text=True, cwd=ROOT)  # fmt: skip
    try:
        assert holder.stdout.readline().strip() == "writing"
        tmp = list(tmp_path.glob(".posterior.zarr.tmp-*"))
        assert len(tmp) == 1
        with pytest.raises(storage.ConcurrentWriteError, match="another process is writing it"):
            _small_store(tmp_path)
        assert storage.sweep_leftovers(tmp_path) == [] and tmp[0].exists()
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait()
    assert tmp[0].exists()  # SIGKILL: the writer could not clean up
    assert storage.sweep_leftovers(tmp_path) == tmp and not tmp[0].exists()
    _small_store(tmp_path)  # the lock died with its holder
    assert sorted(p.name for p in tmp_path.iterdir()) == ["posterior.zarr"]


KILL_DURING_REPLACE = """
import os, signal, shutil, sys
import numpy as np
from depi import storage
from depi.moments import Moments
target, mode = sys.argv[1], sys.argv[2]
storage.save_accumulators(target, Moments(3, *np.ones((4, 50))), 5, 10, ["f"])
if mode == "rename":  # a filesystem without renameat2: target moved aside, then the new one in
    storage._exchange = lambda a, b: False
    real = os.replace
    def replace(a, b):
        real(a, b)
        if ".old-" in str(b):
            os.kill(os.getpid(), signal.SIGKILL)
    os.replace = replace
else:  # swapped atomically, killed before the old store is removed
    exchange = storage._exchange
    def swap_then_die(a, b):
        assert exchange(a, b), "this filesystem cannot swap directories atomically"
        os.kill(os.getpid(), signal.SIGKILL)
    storage._exchange = swap_then_die
storage.save_accumulators(target, Moments(3, *np.full((4, 50), 2.0)), 5, 10, ["f"])
"""


@pytest.mark.parametrize("mode", ["exchange", "rename"])
def test_sigkill_during_a_store_replace(tmp_path, mode):
    target = tmp_path / "posterior.zarr"
    out = subprocess.run([sys.executable, "-c", KILL_DURING_REPLACE, str(target), mode], cwd=ROOT)
    assert out.returncode == -signal.SIGKILL
    leftovers = sorted(p.name.split("-")[0] for p in tmp_path.glob(".posterior.zarr.*-*"))
    if mode == "exchange":  # the new store is in place, whole; the old one is left over
        assert storage.load_accumulators(target).mean[0] == 2.0 and leftovers == [".posterior.zarr.tmp"]
    else:  # no store: the job reruns; both are left over
        assert not target.exists() and leftovers == [".posterior.zarr.old", ".posterior.zarr.tmp"]
        with pytest.raises(storage.IncompleteStoreError, match="no such store"):
            storage.load_accumulators(target)
    assert len(storage.sweep_leftovers(tmp_path)) == len(leftovers)
    _small_store(tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["posterior.zarr"]


def test_leftovers_of_killed_writers_are_removed_by_the_next_run(copy, base):
    run, config = copy
    r = results(run)
    for p in (r / "chains/chain_00/.chunk_0001.zarr.old-deadbeef", r / ".twin.zarr.tmp-deadbeef"):
        shutil.copytree(r / "posterior.zarr", p)
    (r / "summary.json").unlink()  # something to do
    out = snakemake(run, config)
    assert "left by a killed writer" in out.stderr
    assert not list(r.rglob(".*.old-*")) and not list(r.rglob(".*.tmp-*"))
    assert_same_stores(base[0] / "results", run / "results")


# A full disk -------------------------------------------------------------------------------------
@contextlib.contextmanager
def tmpfs(path: Path, size: str):
    path.mkdir(parents=True, exist_ok=True)
    subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)], check=True)
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], check=False)


def _tmpfs_reason():
    if not AS_ROOT:
        return "mounting a small tmpfs needs root"
    if shutil.which("mount") is None:
        return "no mount command"
    return None


FULL_DISK = pytest.mark.skipif(_tmpfs_reason() is not None and not CI, reason=str(_tmpfs_reason()))


@FULL_DISK
def test_a_full_disk_is_reported_with_enospc_and_the_file(tmp_path):
    with tmpfs(tmp_path / "small", "256k") as disk:
        values = np.random.default_rng(0).random((4, 100_000))
        with pytest.raises(OSError, match=rf"No space left on device: writing {disk}/posterior.zarr") as err:
            storage.save_accumulators(disk / "posterior.zarr", Moments(3, *values), 5, 10, ["f"])
        assert err.value.errno == 28 and list(disk.iterdir()) == []  # nothing half-written is left
        with pytest.raises(OSError, match=rf"No space left on device: writing {disk}/summary.json"):
            storage.write_text(disk / "summary.json", "x" * 1_000_000)
        assert list(disk.iterdir()) == []


@FULL_DISK
def test_a_failed_store_write_leaves_nothing_even_with_writes_in_flight(tmp_path):
    """zarr raises on the first chunk that fails while its other chunks' writes run on
    (each making its directory first): without waiting for them, about 1 failed write in
    15 left its temporary store behind, so 60 in a row leave one with probability 0.98."""
    with tmpfs(tmp_path / "small", "256k") as disk:
        values = np.random.default_rng(0).random((4, 100_000))
        for _ in range(60):
            with pytest.raises(OSError, match="No space left on device"):
                storage.save_accumulators(disk / "posterior.zarr", Moments(3, *values), 5, 10, ["f"])
            assert list(disk.iterdir()) == []


@FULL_DISK
def test_a_full_disk_in_the_workflow_names_enospc_and_the_recording(copy, base):
    run, config = copy
    r = results(run)
    shutil.rmtree(r / "recordings")
    with tmpfs(r / "recordings", "64k"):
        out = snakemake(run, config, check=False)
        text = out.stdout + out.stderr
        assert out.returncode != 0
        assert "No space left on device" in text and "writing the recording results/faults/recordings/chain_0" in text
        assert list((r / "recordings").iterdir()) == []
    snakemake(run, config)  # space again: the same command finishes the run
    assert (r / "recordings/chain_00.rrd").stat().st_size > 10_000


# Random kills ----------------------------------------------------------------------------------
def test_random_sigkills_then_resume_is_bit_identical(base, tmp_path):
    """At least 5 SIGKILLs of the whole run (Snakemake and its jobs, like a lost node) at
    random times, each followed by the same command, then to the end: every array of
    every store and every summary number equal to an uninterrupted run's."""
    src, config, seconds = base
    work = tmp_path / "run"
    rng = random.Random(2026)
    kills, stages = 0, []
    cmd = [*SNAKEMAKE, "--directory", str(work), "--cores", "2", "--configfile", str(config)]
    while kills < 5:
        proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                start_new_session=True)  # fmt: skip
        time.sleep(rng.uniform(3.0, max(4.0, 0.6 * seconds)))
        if proc.poll() is not None:  # finished before the kill: start again from scratch
            shutil.rmtree(work)
            continue
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        kills += 1
        stages.append(len(list(results(work).rglob("*.zarr/zarr.json"))) if results(work).exists() else 0)
    snakemake(work, config)
    print(f"{kills} kills; complete stores at each kill: {stages}")
    assert len(set(stages)) > 1, f"every kill landed at the same stage: {stages}"
    assert_same_stores(src / "results", work / "results")
    assert_same_summary(results(src) / "summary.json", results(work) / "summary.json")
    assert not list(results(work).rglob(".*.tmp-*")) and not list(results(work).rglob(".*.old-*"))
