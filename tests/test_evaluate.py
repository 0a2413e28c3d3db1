"""The run: ids, records, batching, hint protocols."""

import json

import numpy as np
import pytest

from gstereo.evaluate import RunConfig, make_hints, run_id, run_split
from gstereo.datasets import create_dataset

SMALL = {"n": 3, "height": 64, "width": 128}


def test_run_id_stable_and_sensitive():
    a = RunConfig(dataset="synthetic", dataset_kwargs=SMALL, guide="test")
    assert run_id(a) == run_id(RunConfig(dataset="synthetic", dataset_kwargs=dict(SMALL), guide="test"))
    assert run_id(a) == run_id(RunConfig(dataset="synthetic", dataset_kwargs=SMALL, guide="test", device="cuda"))
    assert run_id(a) != run_id(RunConfig(dataset="synthetic", dataset_kwargs=SMALL, guide="test", k=1.0))
    # explicit defaults hash like implicit ones
    assert run_id(a) == run_id(RunConfig(dataset="synthetic", dataset_kwargs=SMALL, guide="test", hints="image", density=0.05))


def test_record_written_and_self_describing(tmp_path):
    rec = run_split(RunConfig(dataset="synthetic", dataset_kwargs=SMALL, max_disp=32, guide="test"), tmp_path, progress=False)
    on_disk = json.loads((tmp_path / f"{rec['id']}.json").read_text())
    assert on_disk["id"] == rec["id"] and on_disk["config"]["hints"] == "image"
    assert len(on_disk["per_image"]) == 3 and on_disk["dataset"]["pairs"] == 3
    for key in ("pipeline", "pooled", "regions", "convention", "code_version", "seconds_per_image", "peak_rss_mb"):
        assert key in on_disk
    assert on_disk["hint_density"]["image"] == pytest.approx(0.05, abs=0.01)


def test_batched_network_inference_matches_single():
    base = dict(dataset="synthetic", dataset_kwargs=dict(SMALL, n=4), model="psmnet-tiny", guide="test")
    a = run_split(RunConfig(model_kwargs={"maxdisp": 64}, **base), None, progress=False)
    b = run_split(RunConfig(model_kwargs={"maxdisp": 64, "batch_size": 4}, **base), None, progress=False)
    for ea, eb in zip(a["per_image"], b["per_image"]):
        assert ea["regions"]["all"]["avg"] == pytest.approx(eb["regions"]["all"]["avg"], rel=1e-4)


def test_hints_same_for_baseline_and_guided():
    """NoG compares like with like: the baseline's record uses the guided run's hint pixels."""
    ds = create_dataset("synthetic", **SMALL)
    cfg = RunConfig(dataset="synthetic", dataset_kwargs=SMALL).resolved()
    g1, m1 = make_hints(ds[0], cfg)
    g2, m2 = make_hints(ds[0], RunConfig(dataset="synthetic", dataset_kwargs=SMALL, guide="test").resolved())
    assert np.array_equal(m1, m2) and np.array_equal(g1, g2)
    assert not np.array_equal(m1, make_hints(ds[1], cfg)[1])


def test_hints_depend_on_the_pair_not_its_position(shared_data):
    """`--scenes 000001_10` draws the hints that frame gets in the full split (issue 8 part 6)."""
    from gstereo.evaluate import build_dataset
    from tests.conftest import need

    root = str(need(shared_data, "kitti2015"))
    full = build_dataset(RunConfig(dataset="kitti15", data_root=root).resolved())
    sub = build_dataset(RunConfig(dataset="kitti15", data_root=root, scenes=["000001_10"]).resolved())
    assert full.names()[1] == sub.names()[0] == "000001_10"
    for protocol in ("kitti", "gt", "lidar-sim"):
        cfg = RunConfig(dataset="kitti15", data_root=root, hints=protocol, noise=0.5).resolved()
        g_full, m_full = make_hints(full[1], cfg)
        g_sub, m_sub = make_hints(sub[0], cfg)
        assert m_full.any() and np.array_equal(m_full, m_sub) and np.array_equal(g_full, g_sub), protocol
