# The paper's Tables 5 and 6: SPAFormer against the baselines, one model per method and column.
# A suite file: see docs/benchmarks.md (format) and spaformer/engine/suite_spec.py (machinery).
description: SPAFormer vs the baselines on Chair, Table, Storage and daily objects (paper Tables 5-6)
config: paper/base
# Paper size: the paper trains 800 epochs at batch 128. 30,000 updates is 800 epochs of a category
# with about 4,800 training shapes (an assumption: PartNet-Assembly is not on the development
# machine); one seed (GPU days). The learning rate decays x0.8 every 10% of the run, as the paper's
# 80 of 800 epochs.
budget:
  updates: 30000
  batch_size: 128
  val_every: 300
  lr_decay_every: 3000
  seeds: [0]
# Every method uses the paper's PointNet part encoder.
encoder:
  pointnet_widths: [64, 64, 64, 128, 1024]
  feature_dim: 256
estimate: 24 runs x 30,000 updates at batch 128 on PartNet-Assembly, paper size; GPU days
tables:
  - key: comparison
    title: Comparison with baselines per category (the paper's Tables 5 and 6)
    caption: >-
      One model per method and column; Daily: one model on the 18 daily-object categories.
    row_header: method
    run_name: "{row}-{column}"
    columns:
      - {label: Chair, categories: [Chair]}
      - {label: Table, categories: [Table]}
      - {label: Storage, categories: [StorageFurniture]}
      - label: Daily
        categories: [Bag, Bed, Bottle, Bowl, Clock, Dishwasher, Display, Door, Earphone, Faucet, Hat, Knife,
                     Lamp, Laptop, Mug, Refrigerator, TrashCan, Vase]
    rows:
      - {label: SPAFormer, slug: spaformer}
      # A baseline replaces the whole model section: its own options, the rest its defaults.
      - {label: global, model: {name: global, max_parts: 20}}
      - {label: lstm, model: {name: lstm, max_parts: 20}}
      - {label: dgl, model: {name: dgl, max_parts: 20}}
      - {label: rgl-net, model: {name: rgl-net, max_parts: 20}}
      # SPAFormer's config with the three encodings off.
      - label: vanilla-transformer
        slug: vanilla
        overrides: [model.name=vanilla-transformer, model.order_encoding=false, model.relation_encoding=false,
                    model.symmetry_encoding=false]
