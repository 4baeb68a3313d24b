# The CPU quickstart: a small SPAFormer (parallel generator, all three encodings) trained on the
# built-in synthetic quickstart set (all 21 categories, one multi-task model), sized for a 2-core CPU
# (the README's measured result gives its time and machine). `spaformer quickstart` builds the data,
# trains and evaluates.
name: quickstart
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
  path: data/synthetic-quickstart
  order: diagonal
optim:
  lr: 1.0e-3
  decay_every: 8
  decay_factor: 0.8
  grad_clip: 1.0
loss:
  translation: 1.0
  rotation: 10.0
  shape: 1.0
  matching_points: 32
train:
  epochs: 20
  batch_size: 32
  val_every: 5
  seed: 0
  out_dir: runs/quickstart
