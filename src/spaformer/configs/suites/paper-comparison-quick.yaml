# The quick CPU variant of paper-comparison: the quickstart SPAFormer and the baselines on the
# synthetic quickstart set (built if missing), every run with the same updates, encoder and seeds.
base: paper-comparison.yaml
quick: true
config: quickstart
# 500 updates at batch 8: enough for SPAFormer to overtake the LSTM baseline on Chair (issue 19:
# its training loss crosses below the LSTM's after about 150 updates; 390 updates at batch 8 gave
# test PA 23.1 against the LSTM's 18.0). The learning rate decays x0.8 every 200 updates (the
# quickstart's 8 of 20 epochs).
budget:
  updates: 500
  batch_size: 8
  val_every: 50
  lr_decay_every: 200
  seeds: [0, 1, 2]
# The quickstart SPAFormer's part encoder, for every method.
encoder:
  pointnet_widths: [32, 64, 128]
  feature_dim: 128
estimate: 24 runs x 3 seeds x 500 updates at batch 8 (4,000 training shapes drawn per run)
