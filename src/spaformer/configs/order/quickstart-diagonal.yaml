# The order predictor of the quickstart pose model: predicts the diagonal order (the pattern the
# quickstart SPAFormer was trained with) from the parts alone, on the synthetic quickstart set.
# spaformer train configs/order/quickstart-diagonal.yaml data.path=/tmp/order_qs train.out_dir=...
# Attach the result to a pose checkpoint with spaformer.engine.ordering.attach_order_predictor.
name: order-quickstart-diagonal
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
  path: data/synthetic-quickstart
  order: diagonal
optim:
  lr: 1.0e-3
  decay_every: 8
  decay_factor: 0.7
  grad_clip: 1.0
train:
  epochs: 20
  batch_size: 32
  val_every: 2
  seed: 0
  threads: 1
  out_dir: runs/order-quickstart-diagonal
