# The paper's Table 4: one multi-task model on all 21 categories against one model per category.
# A suite file: see docs/benchmarks.md (format) and spaformer/engine/suite_spec.py (machinery).
description: One model on all categories vs one model per category (paper Table 4)
config: paper/base
# As paper-comparison: 30,000 updates at batch 128, one seed (see there). Every model gets the same
# updates, the multi-task one too (equal compute per model; the paper gives equal epochs instead,
# so its multi-task model makes about 21 times the updates of one specific model).
budget:
  updates: 30000
  batch_size: 128
  val_every: 300
  lr_decay_every: 3000
  seeds: [0]
encoder:
  pointnet_widths: [64, 64, 64, 128, 1024]
  feature_dim: 256
estimate: 1 multitask + 21 specific runs x 30,000 updates at batch 128 on PartNet-Assembly; GPU days
tables:
  - key: multitask
    title: One multi-task model vs one model per category (the paper's Table 4)
    caption: >-
      multitask: one model trained on all 21 categories, scored per category; specific: one model
      per category.
    metrics: [SCD, PA, SR]
    transpose: true
    row_header: category
    run_name: "{row}-{column}"
    columns:
      - {label: all}
      - {label: Bag, categories: [Bag]}
      - {label: Bed, categories: [Bed]}
      - {label: Bottle, categories: [Bottle]}
      - {label: Bowl, categories: [Bowl]}
      - {label: Chair, categories: [Chair]}
      - {label: Clock, categories: [Clock]}
      - {label: Dishwasher, categories: [Dishwasher]}
      - {label: Display, categories: [Display]}
      - {label: Door, categories: [Door]}
      - {label: Earphone, categories: [Earphone]}
      - {label: Faucet, categories: [Faucet]}
      - {label: Hat, categories: [Hat]}
      - {label: Knife, categories: [Knife]}
      - {label: Lamp, categories: [Lamp]}
      - {label: Laptop, categories: [Laptop]}
      - {label: Mug, categories: [Mug]}
      - {label: Refrigerator, categories: [Refrigerator]}
      - {label: StorageFurniture, categories: [StorageFurniture]}
      - {label: Table, categories: [Table]}
      - {label: TrashCan, categories: [TrashCan]}
      - {label: Vase, categories: [Vase]}
    rows:
      - {label: multitask, one_run: true}
      - {label: specific, skip: [all]}
