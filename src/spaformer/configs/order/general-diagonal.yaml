# The order predictor of the general pose model (configs/general.yaml): predicts the diagonal order
# (the pattern the general SPAFormer was trained with) from the parts alone, trained on the same mix
# and with the same input augmentations (fresh point subsets, jitter, part merging) so that it sees
# fused, flat-pack-like decompositions too. Budget: 10 epochs x 100 updates.
#   spaformer train configs/order/general-diagonal.yaml train.out_dir=runs/order-general-diagonal
# Attach the result to the pose checkpoint with spaformer.engine.ordering.attach_order_predictor.
name: order-general-diagonal
model:
  name: order_predictor
  max_parts: 20
  pointnet_widths: [32, 64, 128]
  feature_dim: 128
  d_model: 128
  num_layers: 3
  num_heads: 4
  ffn_dim: 256
  dropout: 0.0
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
  num_workers: 1
optim:
  lr: 1.0e-3
  decay_every: 4
  decay_factor: 0.7
  grad_clip: 1.0
train:
  epochs: 10
  batch_size: 32
  val_every: 5
  seed: 0
  threads: 1
  out_dir: runs/order-general-diagonal
