# The bundled model (src/sphnet/weights/sphnet_hr128_spread_sim2.pt): the high-resolution SphNet (input
# bandwidth 128, a point head) reading range, occupancy and each cell's depth spread, trained on simulated
# scans of fixed sensors on straight and randomised mounts, and of randomised sensors on randomised mounts
# in urban and off-road scenes, with view, beam and weather augmentations. The previous bundled models:
# sphnet_hr128_spread_sim is this recipe on the simulator's earlier, sparser foliage, sphnet_hr128_sim the
# same without the spread channel. `make bundled-model` makes the data and runs
# it with two processes on the CPU:
#   torchrun --nproc_per_node=2 -m sphnet.cli train configs/bundled.yaml --threads 1
model:
  name: sphnet_hr128
  kwargs: {}
projection:
  kind: sphere
  bandwidth: null          # the model's input bandwidth (128)
  range_mean: null         # measured on the first epoch's training scans at start-up
  range_std: null
  max_label_range: 50.0
  channels: [range, spread] # + occupancy; spread: how far the returns of each cell scatter in depth
data:
  train:
    - {name: simulated, root: data/sim-train, sequences: [all], label: fixed}            # hdl64e, vlp16, os1_64
    - {name: simulated, root: data/sim-mount, sequences: [all], label: fixed-tilted}     # the same, random mounts
    - {name: simulated, root: data/sim-random, sequences: [all], label: random}          # random sensor + mount
    - {name: simulated, root: data/sim-offroad, sequences: [all], label: random-offroad}
  val:
    - {name: simulated, root: data/sim-val, sequences: [all], label: sim-val}
  scans_per_epoch: 100     # per training dataset and epoch: 400 scans
  val_scans: null
  workers: 1
  cache_dir: null
  point_samples: 8192
optimizer:
  name: adamw
  lr: 0.002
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
epochs: 40
batch_size: 4
amp: false
seed: 0
out_dir: runs/bundled
device: cpu
threads: 1
log_every: 10
