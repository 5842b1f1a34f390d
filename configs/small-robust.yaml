# The data effect at the first model's budget (issue 16's measurement): the "sphnet_small" preset (bandwidth
# 32) with the scans and epochs of configs/small-sim.yaml (8 epochs of 152 scans, one thread), on the robust
# data and augmentations of configs/bundled.yaml. Make the data as `make bundled-model` does, then
#   sphnet train configs/small-robust.yaml --threads 1
# Fitted to that short schedule (docs/robustness.md): lr 0.005 instead of 0.002, whose loss was still falling
# at the end of its 304 steps. Its first form (small_robust_v1 in docs/robustness.md) and the variant that
# also reads the cells' depth spread (small_robust_spread) are
#   sphnet train configs/small-robust.yaml --threads 1 --set optimizer.lr=0.002 --set out_dir=runs/small-robust-v1
#   sphnet train configs/small-robust.yaml --threads 1 --set batch_size=2
#     --set "projection.channels=[range, spread]" --set out_dir=runs/small-robust-spread
model:
  name: sphnet_small
  kwargs: {}
projection:
  kind: sphere
  bandwidth: null          # the model's input bandwidth (32)
  range_mean: null         # measured on the first epoch's training scans at start-up
  range_std: null
  max_label_range: 50.0
data:
  train:
    - {name: simulated, root: data/sim-train, sequences: [all], label: fixed}            # hdl64e, vlp16, os1_64
    - {name: simulated, root: data/sim-mount, sequences: [all], label: fixed-tilted}     # the same, random mounts
    - {name: simulated, root: data/sim-random, sequences: [all], label: random}          # random sensor + mount
    - {name: simulated, root: data/sim-offroad, sequences: [all], label: random-offroad}
  val:
    - {name: simulated, root: data/sim-val, sequences: [all], label: sim-val}
  scans_per_epoch: 38      # per training dataset and epoch: 152 scans
  val_scans: null
  workers: 1
  cache_dir: null
  point_samples: 8192
optimizer:
  name: adamw
  lr: 0.005
  weight_decay: 0.0001
  schedule: cosine
augmentation:
  rotation: z
  crop_probability: 0.3
  crop_half_width_deg: [30, 180]
  occlusion_probability: 0.2
  ego_probability: 0.2
  beam_subsample_probability: 0.15
  beam_subsample_steps: [2, 4]
  point_dropout_probability: 0.2
  point_dropout_fraction: [0.1, 0.5]
  range_noise_probability: 0.3
  range_noise_sigma_m: [0.0, 0.03]
  fog_probability: 0.05
  fog_extinction_per_m: [0.002, 0.02]
  snow_probability: 0.05
  snow_rate: [0.002, 0.01]
  crosstalk_probability: 0.05
  crosstalk_fraction: [0.002, 0.01]
loss:
  class_weights: inverse_sqrt
  lovasz_weight: 1.0
  point_weight: 1.0
epochs: 8
batch_size: 4
amp: false
seed: 0
out_dir: runs/small-robust
device: cpu
threads: 1
log_every: 10
