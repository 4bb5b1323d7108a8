"""Pinned outputs of the tiny configs: what users rely on, recorded once, checked forever.

``outputs(results)`` reduces an experiment's results tree to what users read from it:

- the SHA-256 of every array (its dtype, shape and bytes) of every result store
  (``moments.zarr``, ``forecast.zarr``, ``twin.zarr``, ``posterior.zarr``, per seed
  too), but not of the chain checkpoints, whose layout is the engine's own business;
- every number of every ``summary.json``, ``seeds.json`` and ``landscape.json``, leaving
  out timings (:func:`compare.is_timing`) and the ``fingerprint`` (provenance, which
  names the storage layout version, not a result).

``tests/data/reference.json`` holds ``outputs()`` of every ``config/test*.yaml`` run at
the commit named in it. ``assert_matches_reference(name, results)`` fails naming each
array or key that differs. Record afresh (only when an issue says the numbers change)::

    python tests/reference.py            # runs every config/test*.yaml in a temp dir
    python tests/reference.py test-nakl  # records one config afresh, keeps the others
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from pinned import pin

pin()  # the recording runs under the kernels the suite checks it under (tests/pinned.py)

import numpy as np  # noqa: E402
import zarr  # noqa: E402
from compare import is_timing  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = Path(__file__).parent / "data" / "reference.json"
JSON_OUTPUTS = ("summary.json", "seeds.json", "landscape.json")
LEFT_OUT = ("fingerprint",)


def _array_sha(a: np.ndarray) -> str:
    h = hashlib.sha256(f"{a.dtype.str}{a.shape}".encode())
    h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def _numbers(x):
    if isinstance(x, dict):
        return {k: _numbers(v) for k, v in x.items() if not is_timing(k) and k not in LEFT_OUT}
    if isinstance(x, list):
        return [_numbers(v) for v in x]
    if isinstance(x, float) and x != x:
        return "nan"
    return x


def outputs(results: Path) -> dict:
    """The user-facing content of one experiment's results tree (see the module doc)."""
    results = Path(results)
    stores, docs = {}, {}
    for dirpath, dirnames, filenames in os.walk(results):
        rel_dir = Path(dirpath).relative_to(results)
        if "chains" in rel_dir.parts:
            dirnames[:] = []
            continue
        for d in list(dirnames):
            if d.endswith(".zarr"):
                dirnames.remove(d)
                for name, node in zarr.open_group(Path(dirpath) / d, mode="r").members(max_depth=None):
                    if isinstance(node, zarr.Array):
                        stores[f"{rel_dir / d}/{name}"] = _array_sha(node[...])
        for f in filenames:
            if f in JSON_OUTPUTS or (rel_dir.parts[:1] == ("landscape",) and f.endswith(".json")):
                docs[str(rel_dir / f)] = _numbers(json.loads((Path(dirpath) / f).read_text()))
    return {"arrays": dict(sorted(stores.items())), "json": dict(sorted(docs.items()))}


def _diff(x, y, where):
    if isinstance(x, dict) and isinstance(y, dict):
        out = [f"{where}.{k}: only in the reference" for k in x.keys() - y.keys()]
        out += [f"{where}.{k}: not in the reference" for k in y.keys() - x.keys()]
        for k in sorted(x.keys() & y.keys()):
            out += _diff(x[k], y[k], f"{where}.{k}")
        return out
    if isinstance(x, list) and isinstance(y, list) and len(x) == len(y):
        return [d for i, (u, v) in enumerate(zip(x, y)) for d in _diff(u, v, f"{where}[{i}]")]
    return [] if (type(x) is type(y) and x == y) else [f"{where}: {x!r} in the reference, {y!r} now"]


def assert_matches_reference(name: str, results: Path) -> None:
    """The outputs of ``config/<name>.yaml`` under ``results`` equal the pinned ones."""
    ref = json.loads(REFERENCE.read_text())["configs"][name]
    now = outputs(results)
    problems = _diff(ref, json.loads(json.dumps(now)), name)
    assert not problems, f"{len(problems)} differences from {REFERENCE.name}:\n" + "\n".join(problems[:40])


def record(only=()) -> dict:
    """Run every config/test*.yaml (test-prediction after test; or the configs ``only``
    and what they compare with) in a fresh directory."""
    names = sorted(p.stem for p in (ROOT / "config").glob("test*.yaml"))
    if only:
        names = [n for n in names if n in only or (n == "test" and "test-prediction" in only)]
    names.sort(key=lambda n: n == "test-prediction")  # compares with `test`
    commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    configs = {}
    with tempfile.TemporaryDirectory() as work:
        for name in names:
            cmd = [sys.executable, "-m", "snakemake", "--snakefile", str(ROOT / "Snakefile"), "--directory", work,
                   "--workflow-profile", str(ROOT / "workflow/profiles/default"), "--cores", "2",
                   "--configfile", str(ROOT / f"config/{name}.yaml")]  # fmt: skip
            subprocess.run(cmd, check=True, cwd=ROOT, capture_output=True)
            configs[name] = outputs(Path(work) / "results" / name)
            print(name, len(configs[name]["arrays"]), "arrays", len(configs[name]["json"]), "json files", flush=True)
    return {"commit": commit, "configs": configs}


if __name__ == "__main__":
    REFERENCE.parent.mkdir(exist_ok=True)
    only = tuple(sys.argv[1:])  # record these configs afresh, keep the others
    data = record(only)
    if only:
        old = json.loads(REFERENCE.read_text())
        data["configs"] = {**old["configs"], **{k: v for k, v in data["configs"].items() if k in only}}
        data["commit"] = {**({n: old["commit"] for n in old["configs"]} if isinstance(old["commit"], str)
                             else old["commit"]), **{n: data["commit"] for n in only}}  # fmt: skip
    REFERENCE.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")
    print("wrote", REFERENCE)
