"""Expert dataset: determinism, resume, refusal to mix OcpConfigs, stored fields."""
from __future__ import annotations

import numpy as np
import pytest

from plannetx_ros.core.config import OcpConfig
from plannetx_ros.core.learning import dataset as ds
from plannetx_ros.core.sampling import is_crash_free


def _gen(path, n=24, seed=3, shard=8, cfg=None):
    return ds.generate(path, cfg or OcpConfig(),
                       ds.DatasetConfig(split="train", n_samples=n, shard_size=shard, seed=seed))


def test_generate_deterministic_fields_and_filter(tmp_path):
    stats = _gen(tmp_path / "a")
    _gen(tmp_path / "b")
    a, b = ds.load(tmp_path / "a"), ds.load(tmp_path / "b")
    assert len(a) == 24 and stats["generated"] == 24 and stats["tried"] >= 24
    assert 0.0 <= stats["rejection_rate"] < 1.0 and stats["samples_per_s"] > 0
    for key in ("x0", "P", "X", "U", "max_slack"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key))
    n = OcpConfig().horizon
    assert a.P.shape == (24, n + 1, ds.P_DIM) and a.X.shape == (24, n + 1, 4) and a.U.shape == (24, n)
    np.testing.assert_allclose(a.T, np.arange(n) * OcpConfig().t_d)
    np.testing.assert_array_equal(a.X[:, 0], a.x0)
    assert all(is_crash_free(s) for s in a.max_slack)
    with np.load(tmp_path / "a" / "shard_00000.npz") as z:
        assert bool(np.all(z["success"])) and not bool(np.any(z["fallback_used"]))
    c = ds.load(_gen(tmp_path / "c", seed=4) and tmp_path / "c")
    assert not np.array_equal(a.x0, c.x0)


def test_resume_regenerates_only_missing_shards(tmp_path):
    _gen(tmp_path / "d")
    full = ds.load(tmp_path / "d")
    (tmp_path / "d" / "shard_00001.npz").unlink()
    stats = _gen(tmp_path / "d")
    assert stats["skipped_shards"] == 2 and stats["generated"] == 8
    again = ds.load(tmp_path / "d")
    np.testing.assert_array_equal(full.U, again.U)


def test_refuses_to_mix_ocp_configs(tmp_path):
    _gen(tmp_path / "e", n=8)
    with pytest.raises(ValueError, match="OcpConfig hash"):
        _gen(tmp_path / "e", n=8, cfg=OcpConfig(w_s=0.4))
    with pytest.raises(ValueError, match="OcpConfig hash"):
        ds.load(tmp_path / "e", OcpConfig(w_s=0.4))
    with pytest.raises(ValueError, match="seed"):
        _gen(tmp_path / "e", n=8, seed=99)


def test_dataset_config_validation():
    with pytest.raises(ValueError, match="split"):
        ds.DatasetConfig(split="holdout")
    with pytest.raises(ValueError, match="shard_size"):
        ds.DatasetConfig(shard_size=0)


def test_parallel_workers_give_the_same_data(tmp_path):
    cfg = OcpConfig()
    ds.generate(tmp_path / "w2", cfg, ds.DatasetConfig(split="val", n_samples=12, shard_size=6, seed=5, workers=2))
    ds.generate(tmp_path / "w1", cfg, ds.DatasetConfig(split="val", n_samples=12, shard_size=6, seed=5, workers=1))
    np.testing.assert_array_equal(ds.load(tmp_path / "w2").U, ds.load(tmp_path / "w1").U)


def test_sampler_options_are_part_of_the_identity(tmp_path):
    _gen(tmp_path / "f", n=8)
    with pytest.raises(ValueError, match="overspeed"):
        ds.generate(tmp_path / "f", OcpConfig(), ds.DatasetConfig(split="train", n_samples=8, shard_size=8, seed=3,
                                                                  overspeed=True))


@pytest.mark.slow
def test_dataset_on_ray_equals_serial(tmp_path):
    """`dataset --ray`: the shards solved as Ray tasks (local instance, 2 CPUs) are the serial ones."""
    pytest.importorskip("ray", reason="ray is the optional extra (requirements-test.txt installs it)")
    from plannetx_ros.cli import main

    common = ["dataset", "--train", "24", "--splits", "train", "--shard-size", "8", "--seed", "4"]
    assert main([*common, "--out", str(tmp_path / "serial")]) == 0
    assert main([*common, "--out", str(tmp_path / "ray"), "--ray", "--workers", "2"]) == 0
    a, b = ds.load(tmp_path / "serial" / "train"), ds.load(tmp_path / "ray" / "train")
    assert len(a) == len(b) == 24
    for key in ("x0", "P", "X", "U"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key))
