# The README's figures: guided SGM on the 2 real KITTI 2015 frames in ../shared/data. From the project root:
#   gstereo reproduce --config docs/figures/experiments.yaml --results /tmp/gstereo-figures
#   gstereo report --config docs/figures/experiments.yaml --results /tmp/gstereo-figures --plots docs/figures
default_profile: null
data_root: ../shared/data
networks: {sgm: {pipeline: sgm}}
models: {sgm: {net: sgm}}
defaults: {guide: none, k: 10, c: 1, seed: 0, max_disp: 192}
datasets:
  kitti15: {dataset: kitti15, root: "{data_root}/kitti2015", split: training, hints: kitti, density: 0.15,
            thresholds: [2, 3, 4, 5], label: KITTI 2015 training}
tables:
  sgm_kitti15:
    title: "Raw and guided SGM on KITTI 2015 (2 frames)"
    columns: [bad2, bad3, avg]
    blocks:
      - eval: kitti15
        rows:
          - {name: SGM, model: sgm, ref: [15.049, 8.843, 2.226]}
          - {name: SGM-gd, model: sgm, guide: test, ref: [6.753, 4.294, 1.680]}
  ablation:
    title: "Guided SGM: k and c (average error, px)"
    kind: grid
    eval: kitti15
    metric: avg
    rows: {param: c, values: [0.1, 1, 10]}
    cols: {param: k, values: [1, 10, 100]}
    groups: [{name: SGM, model: sgm}]   # the paper tunes k and c on the networks only
figures:
  density:
    title: "Average error vs hint density"
    eval: kitti15
    metric: avg
    param: density
    values: [0.01, 0.02, 0.05, 0.1, 0.2]
    run: {hints: gt}
    series: [{name: SGM-gd, model: sgm, guide: test}]
