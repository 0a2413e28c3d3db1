# The paper's seven tables as an experiment matrix (Poggi et al., CVPR 2019, "Guided Stereo Matching").
#
# This is the canonical copy, shipped inside the package. The top-level experiments.yaml of the
# repository `include:`s it and is the file users edit: anything written there is deep-merged over this
# file (mappings merge key by key, lists and scalars replace), like lm-eval's task `include:`.
#
# Sections
#   defaults   RunConfig fields every evaluation run starts from (gstereo.evaluate.RunConfig).
#   networks   name used below -> `pipeline` registered in gstereo.pipelines (profiles swap in tiny nets),
#              `kwargs` for the network (training and evaluation), `eval_kwargs` for evaluation only.
#   datasets   alias -> dataset spec: `dataset` (registry name), `root`, `split`, `scenes`, `kwargs` (more
#              constructor arguments), run fields `hints` (protocol), `density`, `thresholds`, `max_disp`,
#              and `label`, `variant`, `requires`. An evaluation alias may be a list of specs: the report
#              prints one table per `variant`. `requires: PATH` skips a spec whose PATH does not exist.
#   recipes    training schedules: TrainConfig fields (gstereo.training.TrainConfig) by name; `by_net`
#              gives per-network overrides; "{net}" in a value is the network's name.
#   models     alias -> {net, weights} (a checkpoint you have) or {net, train: {dataset, guide, init, recipe}}
#              (the runner trains it first; `init` names another model alias, a dependency), optionally
#              `kwargs` / `eval_kwargs` over the network's. A name with `{net}` is a template expanded once
#              for every network in `learned_nets`.
#   tables     the paper's tables: blocks of rows (model alias, test-time guide, `fusion` baseline wrapping
#              the model: a name or {name, requires, ...kwargs}, `run` = RunConfig overrides),
#              columns (metric keys, `region.metric` for a region other than `all`), the paper's numbers
#              in `ref` (same order as `columns`), and the paper's check-mark columns in `flags`.
#   figures    extra sweeps plotted by `gstereo report` (hint density curve).
#   profiles   named overrides of everything above (entries of networks/datasets/recipes/models are
#              replaced whole, everything else merges key by key); `full` = the paper's protocol on your data (GPU),
#              `cpu` = every table at small scale on procedural synthetic data (+ real samples if present).
version: 1
default_profile: cpu
data_root: data            # {data_root} in paths; --data-root or $GSTEREO_DATA_ROOT override it
mono_dir: "{data_root}/mono"  # {mono_dir}: monocular predictions for Martins et al. (rows skipped without)

defaults:
  guide: none
  k: 10
  c: 1
  density: 0.05
  hints: gt
  seed: 0
  max_disp: 192

learned_nets: [iresnet, psmnet]

# The paper's settings, explicit so that the run ids name them: hints reach the 1/4-resolution volume by
# nearest sampling (pixel (4i, 4j), the official demo's); PSMNet upsamples as the official guided demo
# (align_corners=True on the final trilinear upsampling only), the setting the official weights expect.
networks:
  # guide_channels: all = the paper's whole volume, every correlation channel at its signed disparity
  iresnet: {pipeline: iresnet, kwargs: {guide_mode: nearest, guide_channels: all}}
  psmnet: {pipeline: psmnet, kwargs: {guide_mode: nearest, align_corners: demo}}
  sgm: {pipeline: sgm}
  sgbm: {pipeline: opencv-sgbm}
  mccnn: {pipeline: mccnn-sgm}
  raft: {pipeline: raft-stereo, kwargs: {guide_mode: nearest}}   # the VPP reference's guided RAFT-Stereo

datasets:
  # training sets
  sceneflow: {dataset: sceneflow, root: "{data_root}/sceneflow", split: train}
  kitti12_train: {dataset: kitti12, root: "{data_root}/kitti2012", split: training}
  middlebury_trainingQ: {dataset: middlebury, root: "{data_root}/middlebury2014", split: trainingQ}
  eth3d_ft: {dataset: eth3d, root: "{data_root}/eth3d", split: finetune}   # the paper's 11 fine-tuning scenes
  # evaluation sets (all on training splits: hints are sampled from GT)
  kitti15: {dataset: kitti15, root: "{data_root}/kitti2015", split: training, hints: kitti, density: 0.15, thresholds: [2, 3, 4, 5], label: KITTI 2015 training}
  kitti12: {dataset: kitti12, root: "{data_root}/kitti2012", split: training, hints: kitti, density: 0.15, thresholds: [2, 3, 4, 5], label: KITTI 2012 training}
  middlebury_additionalQ: {dataset: middlebury, root: "{data_root}/middlebury2014", split: additionalQ, thresholds: [0.5, 1, 2, 4], label: Middlebury 2014 additional (Q)}
  middlebury_evalQ: {dataset: middlebury, root: "{data_root}/middlebury2014", split: trainingQ, thresholds: [0.5, 1, 2, 4], label: MiddEval3 trainingQ}
  eth3d_test: {dataset: eth3d, root: "{data_root}/eth3d", split: test, thresholds: [0.5, 1, 2, 4], label: ETH3D training minus the fine-tuning scenes}
  eth3d_all: {dataset: eth3d, root: "{data_root}/eth3d", split: all, thresholds: [0.5, 1, 2, 4], label: ETH3D training (all 27)}
  kitti_raw_0011: {dataset: kitti-raw, root: "{data_root}/kitti_raw", kwargs: {drives: [2011_09_26_drive_0011], gt_root: "{data_root}/kitti_depth"}, hints: lidar, thresholds: [2], label: KITTI raw 2011_09_26_0011 + Velodyne}
  # the `guidance` table: one table per dataset (variant); the specs equal the paper tables' so the
  # unguided runs are shared; the guided rows set the hints (1% / 5% of the GT pixels) themselves
  guidance_eval: &guidance_eval
    - {variant: kitti15, label: KITTI 2015 training, dataset: kitti15, root: "{data_root}/kitti2015", split: training, hints: kitti, density: 0.15, thresholds: [2, 3, 4, 5]}
    - {variant: kitti12, label: KITTI 2012 training, dataset: kitti12, root: "{data_root}/kitti2012", split: training, hints: kitti, density: 0.15, thresholds: [2, 3, 4, 5]}
    - {variant: middlebury, label: MiddEval3 trainingQ, dataset: middlebury, root: "{data_root}/middlebury2014", split: trainingQ, thresholds: [0.5, 1, 2, 4]}
    - {variant: eth3d, label: ETH3D training (all 27), dataset: eth3d, root: "{data_root}/eth3d", split: all, thresholds: [0.5, 1, 2, 4]}
  guidance_eval_nets: *guidance_eval
  guidance_eval_trained: *guidance_eval   # networks trained with hints (-gd-tr, -vpp-tr)
  guidance_eval_mccnn:                   # MC-CNN+SGM runs where its pretrained weights are
    - {variant: middlebury, label: MiddEval3 trainingQ, dataset: middlebury, root: "{data_root}/middlebury2014", split: trainingQ, thresholds: [0.5, 1, 2, 4], requires: "{data_root}/weights/mccnn/mc_cnn_fast_mb_weights.pt"}
    - {variant: kitti15, label: KITTI 2015 training, dataset: kitti15, root: "{data_root}/kitti2015", split: training, hints: kitti, density: 0.15, thresholds: [2, 3, 4, 5], requires: "{data_root}/weights/mccnn/mc_cnn_fast_mb_weights.pt"}

# Where every number comes from (the presets' own sources are in gstereo/training/recipes.py):
recipes:
  # Sec. 4.1: "Both networks were pre-trained on synthetic data following authors' instructions: 10 epochs
  # for PSMNet and 650k iterations for iResNet. The only difference was the batch size of 3 used for PSMNet
  # [...] The proposed guided versions of these networks were trained accordingly following the same protocol."
  sceneflow: {recipe: "{net}-sceneflow"}
  # Sec. 4.1: "Fine-tuning on realistic datasets was carried out following the guidelines from the original
  # works when available. In particular, both papers reported results and a detailed training protocol for
  # KITTI": PSMNet's finetune.py, 300 epochs, lr 1e-3 then 1e-4 after epoch 200 (the -ft-gd-tr models too).
  kitti: {recipe: "{net}-kitti-ft"}
  # Sec. 4.3 (Middlebury): "Regarding fine-tuning, we ran about 300 epochs for each baseline architecture".
  middlebury: {recipe: "{net}-kitti-ft", epochs: 300}
  # Sec. 4.3: "Finally, we fine-tuned iResNet-ft-gd-tr and PSMNet-ft-gd-tr for about 30 epochs, sufficient
  # to reach the best performance."
  middlebury_gd_tr: {recipe: "{net}-kitti-ft", epochs: 30}
  # Sec. 4.4 (ETH3D): "For -ft models, we perform the same number of training epochs as for Middlebury".
  eth3d: {recipe: "{net}-kitti-ft", epochs: 300}
  # the same as Middlebury's -ft-gd-tr ("Training [...] leads to the same outcome noticed during our
  # experiments on Middlebury"; the paper gives no other length).
  eth3d_gd_tr: {recipe: "{net}-kitti-ft", epochs: 30}

models:
  "{net}":                 {net: "{net}", train: {dataset: sceneflow, guide: none, recipe: sceneflow}}
  "{net}-gd-tr":           {net: "{net}", train: {dataset: sceneflow, guide: train, recipe: sceneflow}}
  "{net}-ft-kitti":        {net: "{net}", train: {dataset: kitti12_train, guide: none, init: "{net}", recipe: kitti}}
  "{net}-ft-gd-tr-kitti":  {net: "{net}", train: {dataset: kitti12_train, guide: train, init: "{net}-gd-tr", recipe: kitti}}
  "{net}-ft-mb":           {net: "{net}", train: {dataset: middlebury_trainingQ, guide: none, init: "{net}", recipe: middlebury}}
  "{net}-ft-gd-tr-mb":     {net: "{net}", train: {dataset: middlebury_trainingQ, guide: train, init: "{net}-gd-tr", recipe: middlebury_gd_tr}}
  "{net}-ft-eth3d":        {net: "{net}", train: {dataset: eth3d_ft, guide: none, init: "{net}", recipe: eth3d}}
  "{net}-ft-gd-tr-eth3d":  {net: "{net}", train: {dataset: eth3d_ft, guide: train, init: "{net}-gd-tr", recipe: eth3d_gd_tr}}
  # the `resampling` table: gstereo's edge-aware average instead of the paper's nearest sampling. Models
  # trained with hints are trained with it too; unguided trainings are shared (the mode acts at test time).
  "{net}-avg":                {net: "{net}", eval_kwargs: {guide_mode: average}, train: {dataset: sceneflow, guide: none, recipe: sceneflow}}
  "{net}-gd-tr-avg":          {net: "{net}", kwargs: {guide_mode: average}, train: {dataset: sceneflow, guide: train, recipe: sceneflow}}
  "{net}-ft-kitti-avg":       {net: "{net}", eval_kwargs: {guide_mode: average}, train: {dataset: kitti12_train, guide: none, init: "{net}", recipe: kitti}}
  "{net}-ft-gd-tr-kitti-avg": {net: "{net}", kwargs: {guide_mode: average}, train: {dataset: kitti12_train, guide: train, init: "{net}-gd-tr-avg", recipe: kitti}}
  sgm: {net: sgm}
  # the `guidance` table: a black box, a learned cost with SGM, RAFT-Stereo, and networks trained with VPP
  opencv-sgbm: {net: sgbm}
  mccnn-sgm: {net: mccnn, weights: "{data_root}/weights/mccnn/mc_cnn_fast_mb_weights.pt"}
  "{net}-vpp-tr": {net: "{net}", train: {dataset: sceneflow, guide: train, guidance: vpp, recipe: sceneflow}}
  raft: {net: raft, train: {dataset: sceneflow, guide: none, recipe: sceneflow}}
  raft-gd-tr: {net: raft, train: {dataset: sceneflow, guide: train, recipe: sceneflow}}
  raft-vpp-tr: {net: raft, train: {dataset: sceneflow, guide: train, guidance: vpp, recipe: sceneflow}}

tables:
  ablation:
    title: "Tuning of Gaussian hyper-parameters k and c (average error, px)"
    label: tab:ablation
    kind: grid
    eval: kitti15
    metric: avg
    rows: {param: c, values: [0.1, 1, 10]}
    cols: {param: k, values: [1, 10, 100]}
    groups:
      - {name: iResNet, model: iresnet, baseline_ref: 1.863,
         ref: [[2.054, 1.881, 2.377], [1.885, 1.338, 6.857], [1.624, 1.664, 32.329]]}
      - {name: PSMNet, model: psmnet, baseline_ref: 4.716,
         ref: [[4.711, 4.391, 4.326], [4.540, 3.900, 4.286], [4.539, 3.925, 9.951]]}

  kitti15:
    title: "Experimental results on KITTI 2015"
    label: tab:kitti
    eval: kitti15
    headline: bad3   # Sec. 4.2: "the >3 error rate, usually taken as the reference metric in KITTI"
    flags: [SceneFlow, KITTI 12, Train, Test]
    columns: [bad2, bad3, bad4, bad5, avg]
    blocks:
      - bold: false   # the paper bolds only the fine-tuned block
        rows:
          - {name: iResNet, model: iresnet, flags: [1, 0, 0, 0], ref: [21.157, 11.959, 7.881, 5.744, 1.863]}
          - {name: iResNet-gd, model: iresnet, guide: test, flags: [1, 0, 0, 1], ref: [15.146, 8.208, 5.348, 3.881, 1.431]}
          - {name: iResNet-gd-tr, model: iresnet-gd-tr, guide: test, flags: [1, 0, 1, 1], ref: [7.266, 3.663, 2.388, 1.754, 0.904]}
      - bold: true
        rows:
          - {name: iResNet-ft, model: iresnet-ft-kitti, flags: [1, 1, 0, 0], ref: [9.795, 4.452, 2.730, 1.938, 1.049]}
          - {name: iResNet-ft-gd, model: iresnet-ft-kitti, guide: test, flags: [1, 1, 0, 1], ref: [7.695, 3.812, 2.524, 1.891, 0.994]}
          - {name: iResNet-ft-gd-tr, model: iresnet-ft-gd-tr-kitti, guide: test, flags: [1, 1, 1, 1], ref: [4.577, 2.239, 1.476, 1.099, 0.735]}
      - bold: false   # the paper bolds only the fine-tuned block
        rows:
          - {name: PSMNet, model: psmnet, flags: [1, 0, 0, 0], ref: [39.505, 27.435, 20.844, 16.725, 4.716]}
          - {name: PSMNet-gd, model: psmnet, guide: test, flags: [1, 0, 0, 1], ref: [33.386, 23.125, 17.598, 14.101, 3.900]}
          - {name: PSMNet-gd-tr, model: psmnet-gd-tr, guide: test, flags: [1, 0, 1, 1], ref: [12.310, 3.896, 2.239, 1.608, 1.395]}
      - bold: true
        rows:
          - {name: PSMNet-ft, model: psmnet-ft-kitti, flags: [1, 1, 0, 0], ref: [6.341, 3.122, 2.181, 1.752, 1.200]}
          - {name: PSMNet-ft-gd, model: psmnet-ft-kitti, guide: test, flags: [1, 1, 0, 1], ref: [5.707, 3.098, 2.266, 1.842, 1.092]}
          - {name: PSMNet-ft-gd-tr, model: psmnet-ft-gd-tr-kitti, guide: test, flags: [1, 1, 1, 1], ref: [2.738, 1.829, 1.513, 1.338, 0.763]}

  middlebury:
    title: "Experimental results on Middlebury v3 (additional split, quarter resolution)"
    label: tab:middlebury
    eval: middlebury_additionalQ
    headline: bad2   # the Middlebury v3 benchmark's default (bad 2.0); Sec. 4.3: PSMNet-gd-tr trades >0.5 and >1 for >2 and >4
    flags: [SceneFlow, trainingQ, Train, Test]
    columns: [bad0.5, bad1, bad2, bad4, avg]
    blocks:
      - bold: false   # the paper bolds only the fine-tuned block
        rows:
          - {name: iResNet, model: iresnet, flags: [1, 0, 0, 0], ref: [69.967, 50.893, 30.742, 16.019, 2.816]}
          - {name: iResNet-gd, model: iresnet, guide: test, flags: [1, 0, 0, 1], ref: [62.581, 40.831, 22.154, 10.889, 2.211]}
          - {name: iResNet-gd-tr, model: iresnet-gd-tr, guide: test, flags: [1, 0, 1, 1], ref: [44.385, 25.555, 12.505, 5.776, 1.470]}
      - bold: true
        rows:
          - {name: iResNet-ft, model: iresnet-ft-mb, flags: [1, 1, 0, 0], ref: [69.526, 49.027, 28.178, 14.126, 2.682]}
          - {name: iResNet-ft-gd, model: iresnet-ft-mb, guide: test, flags: [1, 1, 0, 1], ref: [60.979, 36.255, 19.558, 10.136, 2.130]}
          - {name: iResNet-ft-gd-tr, model: iresnet-ft-gd-tr-mb, guide: test, flags: [1, 1, 1, 1], ref: [31.526, 17.045, 8.316, 4.307, 0.930]}
      - bold: false   # the paper bolds only the fine-tuned block
        rows:
          - {name: PSMNet, model: psmnet, flags: [1, 0, 0, 0], ref: [54.717, 33.603, 20.239, 13.304, 5.332]}
          - {name: PSMNet-gd, model: psmnet, guide: test, flags: [1, 0, 0, 1], ref: [53.090, 31.416, 18.619, 12.588, 4.921]}
          - {name: PSMNet-gd-tr, model: psmnet-gd-tr, guide: test, flags: [1, 0, 1, 1], ref: [83.433, 54.147, 7.472, 3.208, 1.732]}
      - bold: true
        rows:
          - {name: PSMNet-ft, model: psmnet-ft-mb, flags: [1, 1, 0, 0], ref: [45.523, 25.993, 15.203, 8.884, 1.964]}
          - {name: PSMNet-ft-gd, model: psmnet-ft-mb, guide: test, flags: [1, 1, 0, 1], ref: [44.004, 25.151, 14.337, 8.676, 1.894]}
          - {name: PSMNet-ft-gd-tr, model: psmnet-ft-gd-tr-mb, guide: test, flags: [1, 1, 1, 1], ref: [32.715, 15.724, 6.937, 3.756, 1.348]}

  eth3d:
    title: "Experimental results on ETH3D (fine-tune / test split of the paper)"
    label: tab:eth
    eval: eth3d_test
    headline: bad2   # as Middlebury; Sec. 4.4: PSMNet-gd-tr "decimates [...] errors greater than 2 and 4 at the cost of [...] 0.5 and 1"
    flags: [SceneFlow, ETH3D, Train, Test]
    columns: [bad0.5, bad1, bad2, bad4, avg]
    blocks:
      - bold: false   # the paper bolds only the fine-tuned block
        rows:
          - {name: iResNet, model: iresnet, flags: [1, 0, 0, 0], ref: [57.011, 36.944, 20.380, 12.453, 5.120]}
          - {name: iResNet-gd, model: iresnet, guide: test, flags: [1, 0, 0, 1], ref: [50.361, 29.767, 16.495, 10.293, 2.717]}
          - {name: iResNet-gd-tr, model: iresnet-gd-tr, guide: test, flags: [1, 0, 1, 1], ref: [26.815, 10.673, 3.555, 1.312, 0.537]}
      - bold: true
        rows:
          - {name: iResNet-ft, model: iresnet-ft-eth3d, flags: [1, 1, 0, 0], ref: [48.360, 26.212, 11.865, 4.678, 0.997]}
          - {name: iResNet-ft-gd, model: iresnet-ft-eth3d, guide: test, flags: [1, 1, 0, 1], ref: [47.539, 22.639, 8.153, 2.445, 0.820]}
          - {name: iResNet-ft-gd-tr, model: iresnet-ft-gd-tr-eth3d, guide: test, flags: [1, 1, 1, 1], ref: [23.433, 8.694, 2.803, 0.876, 0.443]}
      - bold: false   # the paper bolds only the fine-tuned block
        rows:
          - {name: PSMNet, model: psmnet, flags: [1, 0, 0, 0], ref: [45.522, 23.936, 12.550, 7.811, 5.078]}
          - {name: PSMNet-gd, model: psmnet, guide: test, flags: [1, 0, 0, 1], ref: [43.667, 21.140, 10.773, 7.081, 4.739]}
          - {name: PSMNet-gd-tr, model: psmnet-gd-tr, guide: test, flags: [1, 0, 1, 1], ref: [96.976, 71.970, 2.730, 0.512, 1.266]}
      - bold: true
        rows:
          - {name: PSMNet-ft, model: psmnet-ft-eth3d, flags: [1, 1, 0, 0], ref: [28.560, 11.895, 4.272, 1.560, 0.560]}
          - {name: PSMNet-ft-gd, model: psmnet-ft-eth3d, guide: test, flags: [1, 1, 0, 1], ref: [25.707, 10.095, 3.084, 1.123, 0.505]}
          - {name: PSMNet-ft-gd-tr, model: psmnet-ft-gd-tr-eth3d, guide: test, flags: [1, 1, 1, 1], ref: [17.865, 4.195, 1.360, 0.817, 0.406]}

  sgm_kitti:
    title: "Raw and guided SGM on KITTI 2012 (top) and KITTI 2015 (bottom)"
    label: tab:sgm-kitti
    columns: [bad2, bad3, bad4, bad5, avg]
    blocks:
      - name: KITTI 2012
        eval: kitti12
        rows:
          - {name: SGM, model: sgm, ref: [11.845, 8.553, 7.109, 6.261, 2.740]}
          - {name: SGM-gd, model: sgm, guide: test, ref: [5.657, 4.601, 4.162, 3.892, 2.153]}
      - name: KITTI 2015
        eval: kitti15
        rows:
          - {name: SGM, model: sgm, ref: [15.049, 8.843, 6.725, 5.645, 2.226]}
          - {name: SGM-gd, model: sgm, guide: test, ref: [6.753, 4.294, 3.625, 3.282, 1.680]}

  sgm_more:
    title: "Raw and guided SGM on Middlebury v3 training (top), additional (middle) and ETH3D (bottom)"
    label: tab:sgm-more
    columns: [bad0.5, bad1, bad2, bad4, avg]
    blocks:
      - name: Middlebury training
        eval: middlebury_evalQ
        rows:
          - {name: SGM, model: sgm, ref: [62.428, 32.849, 20.620, 15.786, 4.018]}
          - {name: SGM-gd, model: sgm, guide: test, ref: [56.882, 24.608, 12.655, 9.909, 2.975]}
      - name: Middlebury additional
        eval: middlebury_additionalQ
        rows:
          - {name: SGM, model: sgm, ref: [64.264, 31.966, 18.741, 14.675, 4.978]}
          - {name: SGM-gd, model: sgm, guide: test, ref: [59.596, 24.856, 11.307, 8.960, 3.815]}
      - name: ETH3D
        eval: eth3d_all
        rows:
          - {name: SGM, model: sgm, ref: [58.994, 27.356, 10.685, 5.632, 1.433]}
          - {name: SGM-gd, model: sgm, guide: test, ref: [54.051, 20.156, 4.169, 2.459, 1.032]}

  lidar:
    title: "Velodyne LiDAR as the guide, KITTI raw 2011_09_26_0011"
    label: tab:rebuttal
    eval: kitti_raw_0011
    columns:
      - {key: bad2, header: "<2% All"}
      - {key: nog.bad2, header: "<2% NoG"}
      - {key: avg, header: "avg. All"}
      - {key: nog.avg, header: "avg. NoG"}
    blocks:
      - bold: true
        rows:
          - {name: iResNet, model: iresnet, ref: [18.42, 18.37, 1.28, 1.28]}
          - {name: iResNet+Martins et al., model: iresnet, fusion: {name: martins, mono_dir: "{mono_dir}", requires: "{mono_dir}"}, ref: [18.14, 18.09, 1.26, 1.26]}
          - {name: iResNet+Marin et al. (opt.), model: iresnet, fusion: marin, ref: [15.20, 18.37, 1.07, 1.28]}
          - {name: iResNet-gd, model: iresnet, guide: test, ref: [11.12, 10.99, 1.04, 1.03]}
          - {name: iResNet-gd-tr, model: iresnet-gd-tr, guide: test, ref: [5.38, 5.27, 0.77, 0.77]}
      - bold: true
        rows:
          - {name: iResNet-ft, model: iresnet-ft-kitti, ref: [5.29, 5.30, 0.81, 0.81]}
          - {name: iResNet-ft+Martins et al., model: iresnet-ft-kitti, fusion: {name: martins, mono_dir: "{mono_dir}", requires: "{mono_dir}"}, ref: [5.26, 5.28, 0.80, 0.80]}
          - {name: iResNet-ft+Marin et al. (opt.), model: iresnet-ft-kitti, fusion: marin, ref: [4.48, 5.30, 0.67, 0.81]}
          - {name: iResNet-ft-gd, model: iresnet-ft-kitti, guide: test, ref: [3.14, 3.13, 0.64, 0.64]}
          - {name: iResNet-ft-gd-tr, model: iresnet-ft-gd-tr-kitti, guide: test, ref: [1.91, 1.88, 0.55, 0.55]}
      - bold: true
        rows:
          - {name: PSMNet, model: psmnet, ref: [38.60, 38.86, 2.36, 2.37]}
          - {name: PSMNet+Martins et al., model: psmnet, fusion: {name: martins, mono_dir: "{mono_dir}", requires: "{mono_dir}"}, ref: [38.32, 38.58, 2.33, 2.34]}
          - {name: PSMNet+Marin et al. (opt.), model: psmnet, fusion: marin, ref: [34.85, 38.86, 1.99, 2.17]}
          - {name: PSMNet-gd, model: psmnet, guide: test, ref: [33.47, 33.74, 2.07, 2.08]}
          - {name: PSMNet-gd-tr, model: psmnet-gd-tr, guide: test, ref: [21.57, 21.30, 1.60, 1.59]}
      - bold: true
        rows:
          - {name: PSMNet-ft, model: psmnet-ft-kitti, ref: [1.71, 1.73, 0.72, 0.72]}
          - {name: PSMNet-ft+Martins et al., model: psmnet-ft-kitti, fusion: {name: martins, mono_dir: "{mono_dir}", requires: "{mono_dir}"}, ref: [1.82, 1.83, 0.72, 0.72]}
          - {name: PSMNet-ft+Marin et al. (opt.), model: psmnet-ft-kitti, fusion: marin, ref: [1.52, 1.73, 0.66, 0.72]}
          - {name: PSMNet-ft-gd, model: psmnet-ft-kitti, guide: test, ref: [1.13, 1.15, 0.60, 0.61]}
          - {name: PSMNet-ft-gd-tr, model: psmnet-ft-gd-tr-kitti, guide: test, ref: [0.67, 0.67, 0.47, 0.47]}
      - bold: true
        rows:
          - {name: SGM, model: sgm, ref: [9.42, 9.54, 1.24, 1.24]}
          - {name: SGM+Martins et al., model: sgm, fusion: {name: martins, mono_dir: "{mono_dir}", requires: "{mono_dir}"}, ref: [9.41, 9.53, 1.24, 1.24]}
          - {name: SGM+Marin et al. (opt.), model: sgm, fusion: marin, ref: [8.15, 9.54, 1.14, 1.24]}
          - {name: SGM-gd, model: sgm, guide: test, ref: [2.79, 3.03, 0.99, 0.99]}

  resampling:
    title: "Hints at the 1/4-resolution volume on KITTI 2015: nearest sampling (the paper) vs edge-aware average (gstereo)"
    label: tab:resampling
    paper: false   # beyond the paper; the nearest rows carry the paper's KITTI 2015 numbers (tab:kitti)
    eval: kitti15
    flags: [KITTI 12, Train, Average]
    columns: [bad2, bad3, bad4, bad5, avg]
    blocks:
      - rows:
          - {name: iResNet-gd, model: iresnet, guide: test, flags: [0, 0, 0], ref: [15.146, 8.208, 5.348, 3.881, 1.431]}
          - {name: iResNet-gd-avg, model: iresnet-avg, guide: test, flags: [0, 0, 1]}
          - {name: iResNet-gd-tr, model: iresnet-gd-tr, guide: test, flags: [0, 1, 0], ref: [7.266, 3.663, 2.388, 1.754, 0.904]}
          - {name: iResNet-gd-tr-avg, model: iresnet-gd-tr-avg, guide: test, flags: [0, 1, 1]}
      - rows:
          - {name: iResNet-ft-gd, model: iresnet-ft-kitti, guide: test, flags: [1, 0, 0], ref: [7.695, 3.812, 2.524, 1.891, 0.994]}
          - {name: iResNet-ft-gd-avg, model: iresnet-ft-kitti-avg, guide: test, flags: [1, 0, 1]}
          - {name: iResNet-ft-gd-tr, model: iresnet-ft-gd-tr-kitti, guide: test, flags: [1, 1, 0], ref: [4.577, 2.239, 1.476, 1.099, 0.735]}
          - {name: iResNet-ft-gd-tr-avg, model: iresnet-ft-gd-tr-kitti-avg, guide: test, flags: [1, 1, 1]}
      - rows:
          - {name: PSMNet-gd, model: psmnet, guide: test, flags: [0, 0, 0], ref: [33.386, 23.125, 17.598, 14.101, 3.900]}
          - {name: PSMNet-gd-avg, model: psmnet-avg, guide: test, flags: [0, 0, 1]}
          - {name: PSMNet-gd-tr, model: psmnet-gd-tr, guide: test, flags: [0, 1, 0], ref: [12.310, 3.896, 2.239, 1.608, 1.395]}
          - {name: PSMNet-gd-tr-avg, model: psmnet-gd-tr-avg, guide: test, flags: [0, 1, 1]}
      - rows:
          - {name: PSMNet-ft-gd, model: psmnet-ft-kitti, guide: test, flags: [1, 0, 0], ref: [5.707, 3.098, 2.266, 1.842, 1.092]}
          - {name: PSMNet-ft-gd-avg, model: psmnet-ft-kitti-avg, guide: test, flags: [1, 0, 1]}
          - {name: PSMNet-ft-gd-tr, model: psmnet-ft-gd-tr-kitti, guide: test, flags: [1, 1, 0], ref: [2.738, 1.829, 1.513, 1.338, 0.763]}
          - {name: PSMNet-ft-gd-tr-avg, model: psmnet-ft-gd-tr-kitti-avg, guide: test, flags: [1, 1, 1]}

  guidance:
    title: "Beyond the paper: guidance by modulation (-gd, Poggi et al. 2019) vs virtual pattern projection (-vpp, Bartolomei et al. ICCV 2023), hints 1% / 5% of the GT pixels. 'paper' = the VPP README figure 'Performance against competitors', read by eye (bad-2, dataset not named)"
    label: tab:guidance
    paper: false   # beyond the paper; the references are read from a figure of the VPP repository
    columns: [bad2, bad3, avg]
    blocks:
      - name: SGM (census; VPP keeps the original left for the adaptive P2)
        eval: guidance_eval
        rows:
          - {name: SGM, model: sgm}
          - {name: SGM-gd 1%, model: sgm, guide: test, run: &gd1 {hints: gt, density: 0.01}}
          - {name: SGM-gd 5%, model: sgm, guide: test, run: &gd5 {hints: gt, density: 0.05}}
          - {name: SGM-vpp 1%, model: sgm, guide: test, run: &vpp1 {hints: gt, density: 0.01, guidance: vpp}}
          - {name: SGM-vpp 5%, model: sgm, guide: test, run: &vpp5 {hints: gt, density: 0.05, guidance: vpp}}
      - name: OpenCV SGBM (a black box, only VPP can guide it)
        eval: guidance_eval
        rows:
          - {name: OpenCV SGBM, model: opencv-sgbm}
          - {name: OpenCV SGBM-vpp 1%, model: opencv-sgbm, guide: test, run: *vpp1}
          - {name: OpenCV SGBM-vpp 5%, model: opencv-sgbm, guide: test, run: *vpp5}
      - name: MC-CNN fast + SGM (pretrained on Middlebury)
        eval: guidance_eval_mccnn
        rows:
          - {name: MC-CNN+SGM, model: mccnn-sgm}
          - {name: MC-CNN+SGM-gd 1%, model: mccnn-sgm, guide: test, run: *gd1}
          - {name: MC-CNN+SGM-gd 5%, model: mccnn-sgm, guide: test, run: *gd5}
          - {name: MC-CNN+SGM-vpp 1%, model: mccnn-sgm, guide: test, run: *vpp1}
          - {name: MC-CNN+SGM-vpp 5%, model: mccnn-sgm, guide: test, run: *vpp5}
      - name: PSMNet
        eval: guidance_eval_nets
        rows:
          - {name: PSMNet, model: psmnet, ref: [31.1, null, null]}
          - {name: PSMNet-gd 1%, model: psmnet, guide: test, run: *gd1, ref: [31.0, null, null]}
          - {name: PSMNet-gd 5%, model: psmnet, guide: test, run: *gd5, ref: [30.6, null, null]}
          - {name: PSMNet-vpp 1%, model: psmnet, guide: test, run: *vpp1, ref: [16.6, null, null]}
          - {name: PSMNet-vpp 5%, model: psmnet, guide: test, run: *vpp5, ref: [16.1, null, null]}
          - {name: PSMNet-gd-tr 1%, model: psmnet-gd-tr, guide: test, run: *gd1, ref: [20.0, null, null]}
          - {name: PSMNet-gd-tr 5%, model: psmnet-gd-tr, guide: test, run: *gd5, ref: [12.5, null, null]}
      - name: PSMNet trained with VPP
        eval: guidance_eval_trained
        rows:
          - {name: PSMNet-vpp-tr 1%, model: psmnet-vpp-tr, guide: test, run: *vpp1, ref: [14.5, null, null]}
          - {name: PSMNet-vpp-tr 5%, model: psmnet-vpp-tr, guide: test, run: *vpp5, ref: [13.0, null, null]}
      - name: iResNet
        eval: guidance_eval_nets
        rows:
          - {name: iResNet, model: iresnet}
          - {name: iResNet-gd 1%, model: iresnet, guide: test, run: *gd1}
          - {name: iResNet-gd 5%, model: iresnet, guide: test, run: *gd5}
          - {name: iResNet-vpp 1%, model: iresnet, guide: test, run: *vpp1}
          - {name: iResNet-vpp 5%, model: iresnet, guide: test, run: *vpp5}
          - {name: iResNet-gd-tr 1%, model: iresnet-gd-tr, guide: test, run: *gd1}
          - {name: iResNet-gd-tr 5%, model: iresnet-gd-tr, guide: test, run: *gd5}
      - name: iResNet trained with VPP
        eval: guidance_eval_trained
        rows:
          - {name: iResNet-vpp-tr 1%, model: iresnet-vpp-tr, guide: test, run: *vpp1}
          - {name: iResNet-vpp-tr 5%, model: iresnet-vpp-tr, guide: test, run: *vpp5}
      - name: RAFT-Stereo (guided on the level-0 correlation; VPP keeps the original left for the context)
        eval: guidance_eval_nets
        rows:
          - {name: RAFT-Stereo, model: raft, ref: [15.7, null, null]}
          - {name: RAFT-Stereo-gd 1%, model: raft, guide: test, run: *gd1, ref: [13.7, null, null]}
          - {name: RAFT-Stereo-gd 5%, model: raft, guide: test, run: *gd5, ref: [11.6, null, null]}
          - {name: RAFT-Stereo-vpp 1%, model: raft, guide: test, run: *vpp1, ref: [5.9, null, null]}
          - {name: RAFT-Stereo-vpp 5%, model: raft, guide: test, run: *vpp5, ref: [5.2, null, null]}
      - name: RAFT-Stereo trained with hints
        eval: guidance_eval_trained
        rows:
          - {name: RAFT-Stereo-gd-tr 1%, model: raft-gd-tr, guide: test, run: *gd1, ref: [5.2, null, null]}
          - {name: RAFT-Stereo-gd-tr 5%, model: raft-gd-tr, guide: test, run: *gd5, ref: [3.3, null, null]}
          - {name: RAFT-Stereo-vpp-tr 1%, model: raft-vpp-tr, guide: test, run: *vpp1, ref: [3.6, null, null]}
          - {name: RAFT-Stereo-vpp-tr 5%, model: raft-vpp-tr, guide: test, run: *vpp5, ref: [4.1, null, null]}

# The paper's directional claims, checked by `gstereo report` on the records (its claims section;
# `gstereo report --claims` prints only that). Each entry is one claim per block (`blocks: "*"`), per
# metric and per combination of the `for:` values ("{name}" in any string takes each value in turn).
#   table     the table whose cells are compared
#   a, b      the cells: a row name, or in a grid table "group[k=10,c=1]" (a cell) / "group[none]" (no modulation)
#   metrics   metric keys of the table's columns, "headline" (the table's `headline`) or "*" (every column);
#             a grid table compares its `metric`
#   relation  "<": a < factor * b (factor 1 by default; "more than halved" is 0.5);
#             "best": a is the best cell of its grid, or within `within` (relative) of the best
#   margin    the relative improvement it needs to count as shown: (factor * b - a) / (factor * b) >= margin
#             (for "best": ((1 + within) * best - a) / ((1 + within) * best) >= margin); 0.02 is the spread of
#             the cpu profile's 8 synthetic pairs. The paper's own numbers must satisfy every claim (a test).
#   source    the sentence of the paper it comes from
claims:
  - id: "{table}.{net}.gd"
    for: {table: [kitti15, middlebury, eth3d], net: [iResNet, PSMNet]}
    table: "{table}"
    a: "{net}-gd"
    b: "{net}"
    metrics: [headline, avg]
    relation: "<"
    source: "Sec. 1: \"Given sparse (< 5% density) depth inputs, applying our method to pre-trained models always boosts its accuracy, either when the network is trained on synthetic data only or fine-tuned on the target environments.\""
  - id: "{table}.{net}.gd-tr"
    for: {table: [kitti15, middlebury, eth3d], net: [iResNet, PSMNet]}
    table: "{table}"
    a: "{net}-gd-tr"
    b: "{net}-gd"
    metrics: [headline, avg]
    relation: "<"
    source: "Sec. 4.3: \"applying feature enhancement on both pre-trained models or training new instances from scratch gradually reduces the errors as observed on KITTI experiments.\""
  - id: "{table}.{net}.ft"
    for: {table: [kitti15, middlebury, eth3d], net: [iResNet, PSMNet]}
    table: "{table}"
    a: "{net}-ft"
    b: "{net}"
    metrics: [headline, avg]
    relation: "<"
    source: "Sec. 1: \"deep networks are fine-tuned in the target environment to ameliorate domain shift issues\"; Sec. 4.4: \"fine-tuning the baseline models enables to significantly increase the accuracy of both\""
  - id: "{table}.{net}.ft-gd"
    for: {table: [kitti15, middlebury, eth3d], net: [iResNet, PSMNet]}
    table: "{table}"
    a: "{net}-ft-gd"
    b: "{net}-ft"
    metrics: [headline, avg]
    relation: "<"
    source: "Sec. 4.2: \"we can also apply the feature enhancement paradigm to fine-tuned models. [...] our technique applied to the fine-tuned models still improves their accuracy.\""
  - id: "{table}.{net}.ft-gd-tr"
    for: {table: [kitti15, middlebury, eth3d], net: [iResNet, PSMNet]}
    table: "{table}"
    a: "{net}-ft-gd-tr"
    b: "{net}-ft-gd"
    metrics: [headline, avg]
    relation: "<"
    source: "Sec. 4.2: \"fine-tuning the networks pre-trained to exploit feature enhancement leads to the best results across all configurations\""
  - id: "ablation.{net}.beats-none"
    for: {net: [iResNet, PSMNet]}
    table: ablation
    a: "{net}[k=10,c=1]"
    b: "{net}[none]"
    relation: "<"
    source: "Sec. 4.1: \"Table 1 shows how the average error varies with different values of k and c. According to this outcome, for both networks we will fix k and c, respectively, to 10 and 1\""
  - id: "ablation.{net}.best"
    for: {net: [iResNet, PSMNet]}
    table: ablation
    a: "{net}[k=10,c=1]"
    relation: best
    within: 0.05
    margin: 0
    source: "Sec. 4.1: \"According to this outcome, for both networks we will fix k and c, respectively, to 10 and 1 for all the following experiments.\""
  - id: sgm_kitti.all
    table: sgm_kitti
    blocks: "*"
    a: SGM-gd
    b: SGM
    metrics: "*"
    relation: "<"
    source: "Sec. 4.5: \"With both datasets we can notice dramatic improvements in all metrics.\""
  - id: sgm_kitti.halved
    table: sgm_kitti
    blocks: "*"
    a: SGM-gd
    b: SGM
    metrics: [bad2]
    relation: "<"
    factor: 0.5
    source: "Sec. 4.5: \"In particular, the amount of outliers >2 is more than halved\""
  - id: sgm_more.all
    table: sgm_more
    blocks: "*"
    a: SGM-gd
    b: SGM
    metrics: "*"
    relation: "<"
    source: "Sec. 4.5: \"The error rate is reduced by about 5.5% for >0.5 on the three experiments, by about 7.5% for >1, nearly halved on Middlebury and reduced by a factor 2.5 on ETH3D for >2, and by 6, 6 and 3% for >4. Finally, average errors are reduced by 1.1 on Middlebury and 1.4 on ETH3D.\""
  - id: "lidar.{net}{gd}.marin"
    for: {net: [iResNet, iResNet-ft, PSMNet, PSMNet-ft], gd: [-gd, -gd-tr]}
    table: lidar
    a: "{net}{gd}"
    b: "{net}+Marin et al. (opt.)"
    metrics: [bad2, nog.bad2]
    relation: "<"
    source: "Sec. 4.6: \"Our proposal consistently outperforms fusion approaches by a large margin, evaluating on all pixels (All) as well as excluding those with Lidar (NoG) to stress that the improvement yielded by our method is not limited to pixels with associated Lidar measurement\""
  - id: lidar.SGM-gd.marin
    table: lidar
    a: SGM-gd
    b: SGM+Marin et al. (opt.)
    metrics: [bad2, nog.bad2]
    relation: "<"
    source: "Sec. 4.6: \"Our proposal consistently outperforms fusion approaches by a large margin, evaluating on all pixels (All) as well as excluding those with Lidar (NoG)\""

figures:
  density:
    title: "Average error vs hint density"
    eval: kitti15
    metric: avg
    param: density
    values: [0.005, 0.01, 0.02, 0.05, 0.1, 0.2]
    run: {hints: gt}           # density = fraction of the GT pixels, on every dataset
    series:
      - {name: SGM-gd, model: sgm, guide: test}
      - {name: iResNet-gd, model: iresnet, guide: test}
      - {name: iResNet-gd-tr, model: iresnet-gd-tr, guide: test}
      - {name: PSMNet-gd, model: psmnet, guide: test}
      - {name: PSMNet-gd-tr, model: psmnet-gd-tr, guide: test}

profiles:
  # The paper's protocol on your copies of the datasets (laid out as the official downloads, under
  # --data-root). Set `weights:` on a model to use a checkpoint you have instead of training it.
  full:
    defaults: {device: cuda}

  # Every table at small scale on CPU: tiny networks trained for minutes on the procedural synthetic
  # source domain (the SceneFlow stand-in), a second synthetic domain (other textures, lighting, blur,
  # noise) as the target of every table, and where --data-root has them the real samples of
  # ../shared/data (tiny nets trained on synthetic, tested on real pairs: the synthetic-to-real shift).
  # One table per evaluation variant: "synthetic" and "real".
  cpu:
    data_root: ../shared/data
    defaults: {device: cpu, max_disp: 48}
    networks:
      iresnet: {pipeline: iresnet-tiny, kwargs: {guide_mode: nearest, guide_channels: all}, eval_kwargs: {amp: true}}
      # maxdisp: trained at 48, the synthetic pairs' range (12 bins at 1/4); null at evaluation, so
      # that each run searches its own max_disp (192 on KITTI): PSMNet's weights do not depend on it
      psmnet: {pipeline: psmnet-tiny, kwargs: {guide_mode: nearest, maxdisp: 48}, eval_kwargs: {amp: true, maxdisp: null}}
      raft: {pipeline: raft-stereo-tiny, kwargs: {guide_mode: nearest}}
    # The source-domain pretrainings stand for the paper's SceneFlow checkpoints and ship with the package
    # (gstereo/networks/weights: float16, with the command, recipe, seed and code version that made them),
    # so that the main job starts from pretrained networks as the paper's rows do; it trains only the
    # fine-tunes. `gstereo reproduce --profile cpu --retrain` trains them again from the `sceneflow` recipe
    # (about 80 min on 2 cores); a recipe changed here no longer matches them, and they are trained instead.
    # the whole job from an empty results folder, as measured on the final tree (printed up front)
    expected: {minutes: 6.6, minutes_without_real: 4.3, measured: "2026-12-21 on 2 idle cores (AMD EPYC, AVX2): 6 min 37 s / 4 min 19 s"}
    shipped:
      iresnet: iresnet-tiny-source
      iresnet-gd-tr: iresnet-tiny-source-gd-tr
      iresnet-gd-tr-avg: iresnet-tiny-source-gd-tr-avg
      psmnet: psmnet-tiny-source
      psmnet-gd-tr: psmnet-tiny-source-gd-tr
      psmnet-gd-tr-avg: psmnet-tiny-source-gd-tr-avg
    # fixed step counts, no time cap: a resumed or sharded reproduction trains the same weights.
    # Batch 3 (the paper's PSMNet batch), crops 128x256, float32 on CPUs without native bf16
    # (gstereo/precision.py). A guided network and the baseline it is compared with get the same recipe
    # and length, as in the paper; so do a -ft model and its -ft-gd-tr partner.
    recipes:
      sceneflow: {recipe: cpu-tiny, steps: 1500, batch_size: 3, by_net: {iresnet: {recipe: cpu-tiny-iresnet, steps: 3000}, raft: {steps: 30, amp: false}}}
      # 160 fine-tuning steps (1.2 epochs of the 200 target pairs): chosen over 80 on target pairs that no
      # table evaluates (seeds 16, 34, 44), where they improved the pretrained iResNet-tiny 7-14% against 5-9%
      kitti: &tiny_ft {recipe: cpu-tiny-ft, steps: 160, batch_size: 3}
      middlebury: *tiny_ft
      eth3d: *tiny_ft
      # not the paper's 10:1 ratio of -ft to -ft-gd-tr epochs: at this scale every fine-tune is one
      # shared training (same config, same id) and a tenth of 160 steps would barely move the weights
      middlebury_gd_tr: *tiny_ft
      eth3d_gd_tr: *tiny_ft
    datasets:
      # the same target-domain training set stands in for KITTI 12 / trainingQ / the ETH3D split, so the
      # three -ft models of each network are one training run (same config, same id)
      sceneflow: {dataset: synthetic, split: train, kwargs: {domain: source, n: 1000, height: 128, width: 256, max_disp: 48, seed: 1}}
      kitti12_train: &target_train {dataset: synthetic, split: train, kwargs: {domain: target, n: 200, height: 128, width: 256, max_disp: 48, seed: 2}}
      middlebury_trainingQ: *target_train
      eth3d_ft: *target_train
      kitti15:
        - {variant: synthetic, label: "synthetic target, 8 pairs", dataset: synthetic, split: test, kwargs: {domain: target, n: 8, height: 128, width: 256, max_disp: 48, seed: 15}, thresholds: [2, 3, 4, 5]}
        - {variant: real, label: "KITTI 2015 training, real", dataset: kitti15, root: "{data_root}/kitti2015", requires: "{data_root}/kitti2015", split: training, hints: kitti, density: 0.15, thresholds: [2, 3, 4, 5], max_disp: 192}
      kitti12:
        - {variant: synthetic, label: "synthetic target, 8 pairs", dataset: synthetic, split: test, kwargs: {domain: target, n: 8, height: 128, width: 256, max_disp: 48, seed: 12}, thresholds: [2, 3, 4, 5]}
        - {variant: real, label: "KITTI 2012 training, real", dataset: kitti12, root: "{data_root}/kitti2012", requires: "{data_root}/kitti2012", split: training, hints: kitti, density: 0.15, thresholds: [2, 3, 4, 5], max_disp: 192}
      middlebury_additionalQ:
        - {variant: synthetic, label: "synthetic target, 8 pairs", dataset: synthetic, split: test, kwargs: {domain: target, n: 8, height: 128, width: 256, max_disp: 48, seed: 33}, thresholds: [0.5, 1, 2, 4]}
        - {variant: real, label: "MiddEval3 trainingQ, real (standing in for the additional scenes)", dataset: middlebury, root: "{data_root}/middlebury2014", requires: "{data_root}/middlebury2014", split: trainingQ, thresholds: [0.5, 1, 2, 4], max_disp: 80}
      middlebury_evalQ:
        - {variant: synthetic, label: "synthetic target, 8 pairs", dataset: synthetic, split: test, kwargs: {domain: target, n: 8, height: 128, width: 256, max_disp: 48, seed: 34}, thresholds: [0.5, 1, 2, 4]}
        - {variant: real, label: "MiddEval3 trainingQ, real", dataset: middlebury, root: "{data_root}/middlebury2014", requires: "{data_root}/middlebury2014", split: trainingQ, thresholds: [0.5, 1, 2, 4], max_disp: 80}
      eth3d_test:
        - {variant: synthetic, label: "synthetic target, 8 pairs", dataset: synthetic, split: test, kwargs: {domain: target, n: 8, height: 128, width: 256, max_disp: 48, seed: 43}, thresholds: [0.5, 1, 2, 4]}
        - {variant: real, label: "ETH3D training, real (all scenes: the paper's fine-tuning ones included)", dataset: eth3d, root: "{data_root}/eth3d", requires: "{data_root}/eth3d", split: all, thresholds: [0.5, 1, 2, 4], max_disp: 64}
      eth3d_all:
        - {variant: synthetic, label: "synthetic target, 8 pairs", dataset: synthetic, split: test, kwargs: {domain: target, n: 8, height: 128, width: 256, max_disp: 48, seed: 44}, thresholds: [0.5, 1, 2, 4]}
        - {variant: real, label: "ETH3D training, real", dataset: eth3d, root: "{data_root}/eth3d", requires: "{data_root}/eth3d", split: all, thresholds: [0.5, 1, 2, 4], max_disp: 64}
      # the curve runs on the synthetic target only (its 5% point is the KITTI 2015 table's run)
      kitti15_synthetic: {variant: synthetic, label: "synthetic target, 8 pairs", dataset: synthetic, split: test, kwargs: {domain: target, n: 8, height: 128, width: 256, max_disp: 48, seed: 15}, thresholds: [2, 3, 4, 5]}
      kitti_raw_0011:
        - {variant: synthetic, label: "synthetic target, 8 pairs, LiDAR-like hints sampled from GT", dataset: synthetic, split: test, kwargs: {domain: target, n: 8, height: 128, width: 256, max_disp: 48, seed: 11}, hints: lidar-sim, density: null, thresholds: [2]}
      # the `guidance` table on the real samples only, kept small: every method on the 2 KITTI 2015 frames,
      # the classical ones also on Middlebury Motorcycle; no network is trained with hints for it here
      # (the -gd-tr rows reuse the paper tables' trainings; -vpp-tr and RAFT-Stereo-gd-tr: full profile)
      guidance_eval:
        - &kitti15_real {variant: kitti15, label: "KITTI 2015 training, real", dataset: kitti15, root: "{data_root}/kitti2015", requires: "{data_root}/kitti2015", split: training, hints: kitti, density: 0.15, thresholds: [2, 3, 4, 5], max_disp: 192}
        - &mb_real {variant: middlebury, label: "MiddEval3 trainingQ, real", dataset: middlebury, root: "{data_root}/middlebury2014", requires: "{data_root}/middlebury2014", split: trainingQ, thresholds: [0.5, 1, 2, 4], max_disp: 80}
      guidance_eval_nets: [*kitti15_real]
      guidance_eval_trained: []
      guidance_eval_mccnn:
        - {<<: *mb_real, requires: "{data_root}/weights/mccnn/mc_cnn_fast_mb_weights.pt"}
    figures:
      density: {eval: kitti15_synthetic}
