"""experiments.yaml -> runs: counts per table, shared runs, training dependencies, stable ids."""

from __future__ import annotations

import yaml

from gstereo.experiments.config import PACKAGED, load_config, with_profile
from gstereo.experiments.expansion import check_names, expand


def _rows(t):
    return len(t.rows) if t.kind == "rows" else sum(len(g.ref) * len(g.ref[0]) + 1 for g in t.groups)


class TestCardinality:
    def test_rows_per_table(self, make_matrix):
        m = make_matrix("full")
        assert list(m.tables) == ["ablation", "kitti15", "middlebury", "eth3d", "sgm_kitti", "sgm_more", "lidar",
                                  "resampling", "guidance"]
        counts = {n: _rows(t) for n, t in m.tables.items()}
        # ablation: 2 nets x 3 c x 3 k + 2 unguided; -ft tables: 2 nets x 6; SGM: 2 and 3 blocks of 2
        assert counts == {"ablation": 20, "kitti15": 12, "middlebury": 12, "eth3d": 12,
                          "sgm_kitti": 4, "sgm_more": 6, "lidar": 24, "resampling": 16, "guidance": 40}

    def test_runs_per_table_full(self, make_matrix):
        m = make_matrix("full")
        runs = {n: len(set(t.run_ids())) for n, t in m.tables.items()}
        # Martins et al. rows need monocular predictions ({mono_dir}); absent here: 5 rows without runs
        assert runs == {"ablation": 20, "kitti15": 12, "middlebury": 12, "eth3d": 12,
                        "sgm_kitti": 4, "sgm_more": 6, "lidar": 19, "resampling": 16, "guidance": 140}
        assert [len(r.runs) for r in m.tables["lidar"].rows].count(0) == 5
        assert len(m.figures["density"].run_ids()) == 5 * 6
        # 2 nets x (SceneFlow, -gd-tr, and -ft / -ft-gd-tr on KITTI 12, trainingQ, ETH3D, and the
        # resampling table's -gd-tr and -ft-gd-tr trained with average), plus the guidance table's
        # -vpp-tr of both and RAFT-Stereo, -gd-tr, -vpp-tr; guidance: 4 datasets x (SGM 5, SGBM 3, PSMNet 9,
        # iResNet 9, RAFT-Stereo 9 rows), no MC-CNN (its weights are absent)
        assert len(m.trains) == 25

    def test_cpu_profile_shares_finetunes(self, make_matrix):
        m = make_matrix("cpu")
        # no real data under the data root: one "synthetic" variant per table; the guidance table is real only
        assert all(t.variants == ["synthetic"] for n, t in m.tables.items() if n != "guidance")
        assert m.tables["guidance"].variants == [] and not m.tables["guidance"].run_ids()
        # the three target tables fine-tune on the same synthetic target set: one -ft and one -ft-gd-tr per net,
        # plus the resampling table's -gd-tr and -ft-gd-tr trained with average
        assert len(m.trains) == 12
        assert {t.config["model"] for t in m.trains.values()} == {"psmnet-tiny", "iresnet-tiny"}
        assert all(t.config["dataset"] == "synthetic" for t in m.trains.values())

    def test_cpu_profile_real_variants(self, make_matrix, shared_data):
        cfg, name = with_profile(load_config(PACKAGED), "cpu")
        m = expand(cfg, name, make_matrix().results_dir, str(shared_data))
        assert m.tables["kitti15"].variants == ["synthetic", "real"]
        assert m.tables["kitti15"].blocks[0].labels["real"].startswith("KITTI 2015")


class TestResampling:
    """The paper's tables use nearest hint sampling; the resampling table sets average beside it."""

    def test_paper_tables_use_nearest_in_every_profile(self, make_matrix):
        for profile in ("full", "cpu"):
            m = make_matrix(profile)
            paper = [rid for n, t in m.tables.items() if n != "resampling" for rid in t.run_ids()]
            nets = [m.runs[r].config for r in paper if m.runs[r].config["model"].startswith(("psmnet", "iresnet"))]
            assert nets and all(c["model_kwargs"]["guide_mode"] == "nearest" for c in nets)
            trains = [t.config for t in m.trains.values() if t.config["guide"] == "train"]
            assert {c["model_kwargs"]["guide_mode"] for c in trains} == {"nearest", "average"}
        full = make_matrix("full")
        psm = [c for c in (r.config for r in full.runs.values()) if c["model"] == "psmnet"]
        assert psm and all(c["model_kwargs"]["align_corners"] == "demo" for c in psm)

    def test_nearest_rows_are_the_kitti15_runs_and_average_is_trained_with_average(self, make_matrix):
        m = make_matrix("full")
        kitti = {r.name: r.runs for r in m.tables["kitti15"].rows}
        rows = {r.name: r for r in m.tables["resampling"].rows}
        assert len(rows) == 16
        for name, row in rows.items():
            if not name.endswith("-avg"):
                assert row.runs == kitti[name] and row.ref  # the same runs, the paper's numbers
                continue
            avg, near = m.runs[row.runs["main"]], m.runs[rows[name[: -len("-avg")]].runs["main"]]
            assert not row.ref and avg.config["model_kwargs"]["guide_mode"] == "average"
            assert avg.id != near.id
            if "-gd-tr" in name:  # trained with hints: trained with average too, from an average chain
                chain = [m.trains[t] for t in m.trains_for([avg.id])]
                trained = [t.config["model_kwargs"]["guide_mode"] for t in chain if t.config["guide"] == "train"]
                assert trained and set(trained) == {"average"}
                assert avg.needs != near.needs
            else:  # hints at test time only: the same unguided training
                assert avg.needs == near.needs


class TestFeature:
    def test_shared_run_between_tables(self, make_matrix):
        m = make_matrix("full")
        grid = m.tables["ablation"].groups[0]  # iResNet
        k10_c1 = grid.runs["main"][1][1]
        gd_row = m.tables["kitti15"].rows[1]
        assert gd_row.name == "iResNet-gd" and gd_row.runs["main"] == k10_c1
        assert grid.baseline["main"] == m.tables["kitti15"].rows[0].runs["main"]

    def test_dependencies(self, make_matrix):
        m = make_matrix("full")
        row = next(r for r in m.tables["middlebury"].rows if r.name == "PSMNet-ft-gd-tr")
        rid = row.runs["main"]
        chain = m.trains_for([rid])
        assert [m.trains[t].model for t in chain] == ["psmnet-gd-tr", "psmnet-ft-gd-tr-mb"]
        ft = m.trains[chain[1]]
        assert ft.needs == chain[0] and ft.config["init"] == m.trains[chain[0]].checkpoint
        assert ft.config["guide"] == "train" and ft.config["split"] == "trainingQ"
        assert m.runs[rid].config["weights"] == ft.checkpoint
        assert m.root(rid) == chain[0]

    def test_config_fields(self, make_matrix):
        m = make_matrix("full")
        c = m.runs[m.tables["kitti15"].rows[2].runs["main"]].config  # iResNet-gd-tr
        assert (c["model"], c["guide"], c["k"], c["c"], c["hints"], c["density"]) == ("iresnet", "test", 10, 1, "kitti", 0.15)
        assert c["thresholds"] == [2, 3, 4, 5]
        lidar = m.tables["lidar"]
        marin = next(r for r in lidar.rows if r.name.startswith("SGM+Marin"))
        mc = m.runs[marin.runs["main"]].config
        assert mc["model"] == "marin" and mc["model_kwargs"]["base"] == "sgm" and mc["guide"] == "test"

    def test_full_profile_fine_tune_lengths_follow_the_paper(self, make_matrix):
        """Sec. 4.3/4.4: baselines ~300 epochs, -ft-gd-tr ~30 epochs, ETH3D as Middlebury; KITTI: the recipe's 300."""
        m = make_matrix("full")
        by_model = {t.model: t.config for t in m.trains.values()}
        for net in ("iresnet", "psmnet"):
            assert by_model[f"{net}-ft-mb"]["epochs"] == by_model[f"{net}-ft-eth3d"]["epochs"] == 300
            assert by_model[f"{net}-ft-gd-tr-mb"]["epochs"] == by_model[f"{net}-ft-gd-tr-eth3d"]["epochs"] == 30
            for ft in (f"{net}-ft-kitti", f"{net}-ft-gd-tr-kitti"):
                assert by_model[ft]["recipe"] == f"{net}-kitti-ft" and "epochs" not in by_model[ft]
            assert by_model[net]["recipe"] == by_model[f"{net}-gd-tr"]["recipe"] == f"{net}-sceneflow"

    def test_names_registered(self, make_matrix):
        cfg, name = with_profile(load_config(PACKAGED), "cpu")
        check_names(cfg, make_matrix("cpu"))


class TestIds:
    def test_stable_across_loads_and_key_order(self, tmp_path, make_matrix):
        a = make_matrix("cpu")
        data = yaml.safe_load(PACKAGED.read_text())
        data["tables"] = dict(reversed(list(data["tables"].items())))
        data["defaults"] = dict(reversed(list(data["defaults"].items())))
        other = tmp_path / "shuffled.yaml"
        other.write_text(yaml.safe_dump(data, sort_keys=True))
        b = make_matrix("cpu", path=other)
        assert set(a.runs) == set(b.runs) and set(a.trains) == set(b.trains)
        assert a.tables["kitti15"].rows[5].runs == b.tables["kitti15"].rows[5].runs

    def test_results_folder_does_not_change_ids(self, tmp_path, make_matrix):
        """Run ids hash the training's id, not the checkpoint's absolute path (issue 9 part 6)."""
        a, b = make_matrix("full", tmp_path / "one"), make_matrix("full", tmp_path / "elsewhere" / "two")
        assert set(a.runs) == set(b.runs) and set(a.trains) == set(b.trains)
        rid = a.tables["kitti15"].rows[2].runs["main"]  # iResNet-gd-tr: weights from a training
        assert a.runs[rid].config["weights"] != b.runs[rid].config["weights"]
        assert a.runs[rid].config["weights_id"] == f"train:{a.runs[rid].needs}"
        marin = next(r for r in a.tables["lidar"].rows if r.name == "PSMNet+Marin et al. (opt.)").runs["main"]
        assert marin in b.runs and a.runs[marin].config["model_kwargs"]["weights"].startswith(str(tmp_path / "one"))

    def test_change_changes_ids(self, tmp_path, make_matrix):
        a = make_matrix("cpu")
        over = tmp_path / "over.yaml"
        over.write_text(f"include: {PACKAGED}\nprofiles:\n  cpu:\n    defaults: {{seed: 1}}\n")
        b = make_matrix("cpu", path=over)
        assert not set(a.runs) & set(b.runs)
        assert not set(a.trains) & set(b.trains)  # the training seed follows defaults.seed

    def test_recipe_change_only_touches_dependent_runs(self, tmp_path, make_matrix):
        a = make_matrix("cpu")
        over = tmp_path / "over.yaml"
        over.write_text(f"include: {PACKAGED}\nprofiles:\n  cpu:\n    recipes:\n"
                        "      kitti: {recipe: cpu-tiny-ft, steps: 61}\n")
        b = make_matrix("cpu", path=over)
        sgm = lambda m: set(m.tables["sgm_kitti"].run_ids())  # noqa: E731
        assert sgm(a) == sgm(b)
        kitti_ft = lambda m: m.tables["kitti15"].rows[3].runs["synthetic"]  # noqa: E731
        assert kitti_ft(a) != kitti_ft(b)
        assert m_rows(a, "kitti15", 0) == m_rows(b, "kitti15", 0)
        # an override of a profile's recipe replaces it whole (its by_net is gone too)
        ft = next(t for t in b.trains.values() if t.model == "iresnet-ft-kitti")
        assert ft.config["steps"] == 61


def m_rows(m, table, i):
    return m.tables[table].rows[i].runs


def test_cpu_psmnet_trains_at_48_and_each_run_searches_its_range(tmp_path):
    """The cpu profile trains PSMNet-tiny at maxdisp 48 (the synthetic range) and evaluates each run
    at the run's max_disp: 48 on synthetic, 192 on the real KITTI frames."""
    from gstereo.evaluate import RunConfig, build_pipeline

    root = tmp_path / "real"
    (root / "kitti2015").mkdir(parents=True)
    cfg, name = with_profile(load_config(PACKAGED), "cpu")
    m = expand(cfg, name, tmp_path / "results", str(root))
    trains = [t for t in m.trains.values() if t.config["model"] == "psmnet-tiny"]
    assert trains and all(t.config["model_kwargs"]["maxdisp"] == 48 for t in trains)
    ranges = {}
    for r in m.runs.values():
        c = r.config
        if c["model"] == "psmnet-tiny" and c["max_disp"] not in ranges.setdefault(c["dataset"], set()):
            ranges[c["dataset"]].add(c["max_disp"])
            pipe = build_pipeline(RunConfig(model=c["model"], model_kwargs=c["model_kwargs"], max_disp=c["max_disp"]))
            assert pipe.cfg["maxdisp"] == c["max_disp"]
    assert ranges["kitti15"] == {192} and ranges["synthetic"] == {48}


def test_an_unguided_training_does_not_depend_on_hint_only_options(tmp_path):
    """guide_mode, guide_channels and c_units act only on hints: two networks that differ in them train
    to one id without hints, to two ids with them."""
    import copy

    cfg, name = with_profile(load_config(PACKAGED), "cpu")
    ids = {}
    for mode, channels in (("nearest", "all"), ("average", "nonnegative")):
        c = copy.deepcopy(cfg)
        c.data["networks"]["iresnet"]["kwargs"].update(guide_mode=mode, guide_channels=channels)
        m = expand(c, name, tmp_path / "results", str(tmp_path / "none"), retrain=True)
        ids[mode] = {t.model: tid for tid, t in m.trains.items()}
    assert ids["nearest"]["iresnet"] == ids["average"]["iresnet"]
    assert ids["nearest"]["iresnet-gd-tr"] != ids["average"]["iresnet-gd-tr"]
