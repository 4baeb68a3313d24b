# The paper's Tables 1-3: generator variants, assembly order patterns and encoding combinations.
# A suite file: see docs/benchmarks.md (format) and spaformer/engine/suite_spec.py (machinery).
description: Generator variants, order patterns and encoding combinations (paper Tables 1-3)
config: paper/base
# As paper-comparison: 30,000 updates at batch 128, one seed (see there).
budget:
  updates: 30000
  batch_size: 128
  val_every: 300
  lr_decay_every: 3000
  seeds: [0]
encoder:
  pointnet_widths: [64, 64, 64, 128, 1024]
  feature_dim: 256
estimate: 14 runs x 30,000 updates at batch 128 at paper size on PartNet-Assembly; GPU days
tables:
  - key: generator
    title: Generator variants (the paper's Table 1, Table category)
    row_header: generator
    run_name: "generator-{row}"
    columns:
      - {label: Table, categories: [Table]}
    rows:
      - {label: parallel, overrides: [model.generator=parallel]}
      - {label: autoregressive, overrides: [model.generator=autoregressive]}
  - key: order
    title: Assembly order patterns (the paper's Table 2, Chair category)
    row_header: order
    run_name: "order-{row}"
    columns:
      - {label: Chair, categories: [Chair]}
    rows:
      - {label: random, overrides: [data.order=random]}
      - {label: top_to_bottom, overrides: [data.order=top_to_bottom]}
      - {label: bottom_to_top, overrides: [data.order=bottom_to_top]}
      - {label: descending_size, overrides: [data.order=descending_size]}
      - {label: diagonal, overrides: [data.order=diagonal]}
  - key: encodings
    title: Encoding combinations (the paper's Table 3, Chair category)
    row_header: row
    run_name: "encodings-{row}"
    # Check-mark columns and the config key each one switches.
    flags: {OEnc: model.order_encoding, REnc: model.relation_encoding, SEnc: model.symmetry_encoding}
    columns:
      - {label: Chair, categories: [Chair]}
    rows:
      - {label: 1-none, flags: {OEnc: false, REnc: false, SEnc: false}}
      - {label: 2-r, flags: {OEnc: false, REnc: true, SEnc: false}}
      - {label: 3-s, flags: {OEnc: false, REnc: false, SEnc: true}}
      - {label: 4-o, flags: {OEnc: true, REnc: false, SEnc: false}}
      - {label: 5-or, flags: {OEnc: true, REnc: true, SEnc: false}}
      - {label: 6-os, flags: {OEnc: true, REnc: false, SEnc: true}}
      - {label: 7-ors, flags: {OEnc: true, REnc: true, SEnc: true}}
