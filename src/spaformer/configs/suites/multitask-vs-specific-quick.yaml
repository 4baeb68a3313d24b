# The quick CPU variant of multitask-vs-specific: the quickstart SPAFormer on the synthetic
# quickstart set, with the budget and encoder of paper-comparison-quick (see there).
base: multitask-vs-specific.yaml
quick: true
config: quickstart
budget:
  updates: 500
  batch_size: 8
  val_every: 50
  lr_decay_every: 200
  seeds: [0, 1, 2]
encoder:
  pointnet_widths: [32, 64, 128]
  feature_dim: 128
estimate: 22 runs x 3 seeds x 500 updates at batch 8 (4,000 training shapes drawn per run)
