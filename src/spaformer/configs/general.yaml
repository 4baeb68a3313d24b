# The general model: one SPAFormer for parts it has never seen (issue: real furniture).
# Trained on a mix of the full synthetic benchmark (21 categories) and the flat-pack synthetic
# furniture (fused parts, panels, drawers, plinths), with the model's inputs computed from part
# geometry alone (spaformer.data.inputs) and the training
# augmentations on: a fresh subset of 256 of each part's stored points every epoch, small jitter,
# and part merging (touching parts fused, as in flat-pack furniture). The real IKEA furniture is
# the test set (docs/results/real-furniture/): never add it to this mix.
#
# Build the two datasets first (docs/results/real-furniture/README.md):
#   spaformer data synth --preset full --out data/synthetic-full --workers 2
#   spaformer data synth --preset flatpack --shapes 2000 --out data/synthetic-flatpack --workers 2
# A ShapeAssembly set can join the mix (data.mix=[...]; see docs/shapeassembly.md).
# Budget: an epoch is data.epoch_shapes / train.batch_size = 100 optimizer updates; 70 epochs
# (7,000 updates) took 1 h 34 min on 2 CPU cores (train.threads=1) (docs/results/real-furniture/README.md).
# The model has the quickstart's size (0.50 M parameters): at 500 updates a d256 variant (PointNet
# 64-128-256/256, 4 layers, 2.49 M parameters, same learning rate) reached validation PA 4.6 against
# 14.3 for this one, which is also 1.7x faster per update (docs/results/real-furniture/README.md).
name: general
model:
  name: spaformer
  generator: parallel
  max_parts: 20
  pointnet_widths: [32, 64, 128]
  feature_dim: 128
  d_model: 128
  num_layers: 3
  num_heads: 4
  ffn_dim: 256
  dropout: 0.0
  order_encoding: true
  symmetry_encoding: true
  relation_encoding: true
data:
  path: data/synthetic-full
  mix: [data/synthetic-flatpack]
  mix_weights: [0.65, 0.35]
  epoch_shapes: 3200
  order: diagonal
  points_per_part: 256
  resample: true
  jitter: 0.003
  merge_probability: 0.3
  merge_max_members: 3
  # Part merging rebuilds a merged shape's frames, symmetry flags and contacts: ~0.8 s per batch of
  # 32 in the main process. One loader process next to one torch thread doubles the updates per
  # hour on 2 cores (50 updates: 56.3 s without the worker, 29.6 s with it and identical losses,
  # 41.6 s with it and 2 torch threads; docs/performance.md, "Data loading").
  num_workers: 1
optim:
  lr: 1.0e-3
  decay_every: 10
  decay_factor: 0.8
  grad_clip: 1.0
loss:
  translation: 1.0
  rotation: 10.0
  shape: 1.0
  matching_points: 32
train:
  epochs: 70
  batch_size: 32
  val_every: 5
  threads: 1  # the other core loads the data (data.num_workers above)
  bf16: false  # float32 everywhere: the shipped run's numbers, comparable on any CPU
  snapshot_every: 10  # checkpoints/step-N every 1,000 updates: the real-furniture learning curve
  seed: 0
  out_dir: runs/general
