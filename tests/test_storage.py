"""Stores are atomic; incomplete or foreign stores are refused."""

import numpy as np
import pytest
import zarr
from conftest import random_problem, twin_settings

from depi import storage
from depi.models import get_model
from depi.sampler import SamplerSettings, init_state, sample
from depi.twin import make_twin


def test_twin_round_trip_with_dimension_names(tmp_path):
    model = get_model("lorenz96")
    twin = make_twin(model, 20, [8.17], **twin_settings(seed=2))
    storage.save_twin(tmp_path / "twin.zarr", twin, model.name, model.param_names)
    back = storage.load_twin(tmp_path / "twin.zarr")
    np.testing.assert_array_equal(back.truth, twin.truth)
    np.testing.assert_array_equal(back.obs.mask, twin.obs.mask)
    np.testing.assert_array_equal(back.obs.y, twin.obs.y)
    g = zarr.open_group(tmp_path / "twin.zarr", mode="r")
    assert g["y"].metadata.dimension_names == ("time", "component")
    assert storage.load_observations(tmp_path / "twin.zarr").mask.sum() == twin.obs.mask.sum()


def test_interrupted_write_leaves_nothing(tmp_path):
    target = tmp_path / "ck.zarr"
    with pytest.raises(RuntimeError):
        with storage.atomic_group(target, "checkpoint") as g:
            g.create_array("path", data=np.zeros(3))
            raise RuntimeError("killed")
    assert not target.exists() and list(tmp_path.iterdir()) == []


def test_unmarked_store_is_refused(tmp_path):
    g = zarr.open_group(tmp_path / "half.zarr", mode="w")
    g.attrs.update({"depi_layout": storage.LAYOUT_VERSION, "kind": "checkpoint", "complete": False})
    with pytest.raises(storage.IncompleteStoreError, match="not marked complete"):
        storage.load_checkpoint(tmp_path / "half.zarr")
    with pytest.raises(storage.IncompleteStoreError, match="no such store"):
        storage.load_checkpoint(tmp_path / "missing.zarr")


def test_replacing_an_existing_checkpoint(tmp_path):
    problem = random_problem("lorenz96", 5, 4, 0)
    cfg = SamplerSettings(anneal_sweeps=5, settle_sweeps=5)
    state = init_state(problem, cfg, 0)
    target = tmp_path / "ck.zarr"
    storage.save_checkpoint(target, state, sample(problem, cfg, state, 3), cfg)
    storage.save_checkpoint(target, state, sample(problem, cfg, state, 20), cfg)
    loaded, trace, attrs = storage.load_checkpoint(target)
    assert loaded.sweep == 23 and attrs["settings"]["anneal_sweeps"] == 5
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ck.zarr"]


def test_a_store_of_an_older_layout_is_refused_by_name(tmp_path):
    problem = random_problem("lorenz96", 5, 4, 0)
    cfg = SamplerSettings(anneal_sweeps=5, settle_sweeps=5)
    state = init_state(problem, cfg, 0)
    target = tmp_path / "ck.zarr"
    storage.save_checkpoint(target, state, sample(problem, cfg, state, 3), cfg)
    g = zarr.open_group(target, mode="r+")
    g.attrs["depi_layout"] = 2  # as written before the kernels' own state had its own groups
    with pytest.raises(storage.IncompleteStoreError, match=r"ck.zarr: layout version 2, expected 11 \(written by "
                                                           r"another depi version; since then 3: each kernel's own "
                                                           r"state in its checkpoint group kernel/<name>"):  # fmt: skip
        storage.load_checkpoint(target)
    g.attrs["depi_layout"] = 5  # before the per-draw energy and divergence flag in the trace
    with pytest.raises(storage.IncompleteStoreError, match=r"layout version 5, expected 11 .*since then 6: the trace "
                                                           r"holds each thinned sample's energy H and divergence "
                                                           r"flag \(trace/sample_energy, trace/sample_diverging"):  # fmt: skip
        storage.load_checkpoint(target)
    g.attrs["depi_layout"] = 6  # before the warm-up's sum of Gauss-Newton Hessians in a gradient kernel's state
    with pytest.raises(storage.IncompleteStoreError, match=r"layout version 6, expected 11 .*since then 7: a gradient "
                                                           r"kernel's checkpoint state holds the warm-up's running "
                                                           r"sum of Gauss-Newton Hessians"):  # fmt: skip
        storage.load_checkpoint(target)
    g.attrs["depi_layout"] = 7  # before dual averaging's state in a gradient kernel's state
    with pytest.raises(storage.IncompleteStoreError, match=r"layout version 7, expected 11 .*since then 8: a gradient "
                                                           r"kernel's checkpoint state holds its dual averaging"):  # fmt: skip
        storage.load_checkpoint(target)
    g.attrs["depi_layout"] = 8  # before the split integrator's centre in a gradient kernel's state
    with pytest.raises(storage.IncompleteStoreError, match=r"layout version 8, expected 11 .*since then 9: a gradient "
                                                           r"kernel's checkpoint state holds the split integrator's centre"):  # fmt: skip
        storage.load_checkpoint(target)
    g.attrs["depi_layout"] = 9  # before the Laplace moves' proposal in kernel hmc's state
    with pytest.raises(storage.IncompleteStoreError, match=r"layout version 9, expected 11 .*since then 10: kernel "
                                                           r"hmc's checkpoint state holds its Laplace moves' proposal"):  # fmt: skip
        storage.load_checkpoint(target)
    g.attrs["depi_layout"] = 10  # before the Laplace moves' proposal from the Laplace marginal
    with pytest.raises(storage.IncompleteStoreError, match=r"layout version 10, expected 11 .*since then 11: kernel "
                                                           r"hmc's Laplace moves' proposal is made once from the "
                                                           r"Laplace marginal"):  # fmt: skip
        storage.load_checkpoint(target)
    g.attrs["depi_layout"] = 1  # before fingerprints: both changes are named
    with pytest.raises(storage.IncompleteStoreError, match=r"layout version 1, .*since then 2: fingerprints.*; 3: "):
        storage.load_checkpoint(target)


def test_every_file_of_a_store_is_in_its_manifest(tmp_path):
    problem = random_problem("lorenz96", 5, 4, 0)
    cfg = SamplerSettings(anneal_sweeps=5, settle_sweeps=5)
    state = init_state(problem, cfg, 0)
    target = tmp_path / "ck.zarr"
    storage.save_checkpoint(target, state, sample(problem, cfg, state, 3), cfg, fingerprint={"seed": 3})
    attrs = zarr.open_group(target, mode="r").attrs.asdict()
    files = sorted(p.relative_to(target).as_posix() for p in target.rglob("*") if p.is_file())
    assert sorted(attrs["manifest"]) == [f for f in files if f != "zarr.json"]
    assert "trace/samples_path/zarr.json" in attrs["manifest"] and attrs["fingerprint"] == {"seed": 3}
    storage.verify(target)
