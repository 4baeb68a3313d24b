# The quick CPU variant of shapeassembly-comparison: the budget and encoder of paper-comparison-quick
# on the ShapeAssembly quick set (1,000 programs per category, 256 points per part).
base: shapeassembly-comparison.yaml
quick: true
config: quickstart
data: data/shapeassembly-quick
data_hint: >-
  build it from the ShapeAssembly programs (see docs/shapeassembly.md): spaformer data shapeassembly
  PROGRAMS_DIR --partnet-splits ../shared/data/partnet_samples/stats --out data/shapeassembly-quick
  --points 256 --limit 1000 --workers 2
budget:
  updates: 500
  batch_size: 8
  val_every: 50
  lr_decay_every: 200
  seeds: [0, 1, 2]
encoder:
  pointnet_widths: [32, 64, 128]
  feature_dim: 128
estimate: 18 runs x 3 seeds x 500 updates at batch 8 on the ShapeAssembly quick set
