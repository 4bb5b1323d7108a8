"""Compare two runs' results exactly: every zarr array, and summary.json without timings.

Import it from a test like the other sibling modules (``from compare import ...``)::

    assert_same_stores(local / "results/test", slurm / "results/test")
    assert_same_summary(local / "results/test/summary.json", slurm / "results/test/summary.json")

``assert_same_stores(a, b)``
    Both trees must hold the same ``*.zarr`` stores (by path relative to ``a`` / ``b``;
    a store is not searched for stores inside it), each store the same arrays and
    groups at every depth (``trace/accept`` and so on), and every array the same shape,
    dtype and values (``np.testing.assert_array_equal(..., strict=True)``; NaNs in the
    same places count as equal). Attributes are not compared (they hold timings).
``assert_same_summary(a, b)``
    Two summary.json files (or already-loaded dicts): the same keys, and equal values
    (numbers exactly, strings, lists, nested dicts such as ``per_chain``), leaving out
    every key that is a timing (:func:`is_timing`), at any depth.
``is_timing(key)``
    True for a key containing ``seconds``, ``wall`` or ``per_s`` (``wall_seconds``,
    ``cpu_seconds``, ``ess_per_s_f``, ...): measured, not computed, so a run elsewhere differs.

Every failure message names the store and array, or the file and key path (``per_chain[1].f_mean``).
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import zarr

__all__ = ["assert_same_stores", "assert_same_summary", "is_timing", "TIMING_KEYS"]

TIMING_KEYS = ("seconds", "wall", "per_s")


def is_timing(key: str) -> bool:
    """Whether a summary key is a measured time or rate (left out of comparisons)."""
    return any(t in key for t in TIMING_KEYS)


def _stores(root: Path) -> list[str]:
    """Relative paths of the ``*.zarr`` directories under root (not descending into them)."""
    found = []
    for dirpath, dirnames, _ in os.walk(root):
        for d in list(dirnames):
            if d.endswith(".zarr"):
                found.append(os.path.relpath(os.path.join(dirpath, d), root))
                dirnames.remove(d)
    return sorted(found)


def _members(store: Path) -> tuple[dict[str, zarr.Array], set[str]]:
    """A store's arrays by path (``trace/accept``) and its group paths, at every depth."""
    arrays, groups = {}, set()
    for name, node in zarr.open_group(store, mode="r").members(max_depth=None):
        if isinstance(node, zarr.Array):
            arrays[name] = node
        else:
            groups.add(name)
    return arrays, groups


def assert_same_stores(a: Path, b: Path) -> None:
    """Every array of every zarr store under ``a`` equals the one under ``b`` (see module doc)."""
    a, b = Path(a), Path(b)
    sa, sb = _stores(a), _stores(b)
    assert sa, f"no *.zarr store under {a}"
    only_a, only_b = sorted(set(sa) - set(sb)), sorted(set(sb) - set(sa))
    assert sa == sb, f"different stores: only under {a}: {only_a}; only under {b}: {only_b}"
    for rel in sa:
        (arrays_a, groups_a), (arrays_b, groups_b) = _members(a / rel), _members(b / rel)
        assert groups_a == groups_b, f"{rel}: different groups {sorted(groups_a)} != {sorted(groups_b)}"
        assert arrays_a.keys() == arrays_b.keys(), (
            f"{rel}: different arrays: only in {a}: {sorted(arrays_a.keys() - arrays_b.keys())}; "
            f"only in {b}: {sorted(arrays_b.keys() - arrays_a.keys())}"
        )
        assert arrays_a, f"{rel}: a store without arrays"
        for name in sorted(arrays_a):
            np.testing.assert_array_equal(arrays_a[name][...], arrays_b[name][...], strict=True,
                                          err_msg=f"store {rel}, array {name}")  # fmt: skip


def _load(s) -> dict:
    return s if isinstance(s, dict) else json.loads(Path(s).read_text())


def _compare(x, y, where: str) -> None:
    if isinstance(x, dict) and isinstance(y, dict):
        kx = {k for k in x if not is_timing(k)}
        ky = {k for k in y if not is_timing(k)}
        only_x, only_y = sorted(kx - ky), sorted(ky - kx)
        assert kx == ky, f"{where or 'top level'}: different keys: only in a {only_x}, only in b {only_y}"
        for k in sorted(kx):
            _compare(x[k], y[k], f"{where}.{k}" if where else k)
    elif isinstance(x, list) and isinstance(y, list):
        assert len(x) == len(y), f"{where}: lengths {len(x)} != {len(y)}"
        for i, (u, v) in enumerate(zip(x, y)):
            _compare(u, v, f"{where}[{i}]")
    elif isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y):
        pass
    else:
        assert type(x) is type(y) and x == y, f"{where}: {x!r} != {y!r}"


def assert_same_summary(a, b) -> None:
    """Two summary.json files (paths or dicts) agree in everything but timings (see module doc)."""
    try:
        _compare(_load(a), _load(b), "")
    except AssertionError as e:
        if isinstance(a, dict):
            raise
        raise AssertionError(f"{a} vs {b}: {e}") from None
