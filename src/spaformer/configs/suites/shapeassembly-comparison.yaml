# The comparison's furniture columns on PartNet's real part layouts: the ShapeAssembly set with
# PartNet's official splits (docs/shapeassembly.md). Its programs carry a non-commercial licence,
# so the set is never built automatically.
base: paper-comparison.yaml
description: SPAFormer vs the baselines on PartNet chair/table/storage layouts (ShapeAssembly)
data: data/shapeassembly
data_hint: >-
  build it from the ShapeAssembly programs (see docs/shapeassembly.md): spaformer data shapeassembly
  PROGRAMS_DIR --partnet-splits ../shared/data/partnet_samples/stats --out data/shapeassembly
estimate: 18 runs x 30,000 updates at batch 128 on the full PartNet-split ShapeAssembly set; GPU days
tables:
  - key: comparison
    title: >-
      Comparison with baselines on PartNet's furniture layouts (ShapeAssembly cuboids; the paper's
      Table 5 categories)
    caption: >-
      One model per method and column, trained and tested on PartNet's official splits of the
      ShapeAssembly programs (box parts with PartNet's real part layouts).
    row_header: method
    run_name: "{row}-{column}"
    columns:
      - {label: Chair, categories: [Chair]}
      - {label: Table, categories: [Table]}
      - {label: Storage, categories: [StorageFurniture]}
    rows:
      - {label: SPAFormer, slug: spaformer}
      - {label: global, model: {name: global, max_parts: 20}}
      - {label: lstm, model: {name: lstm, max_parts: 20}}
      - {label: dgl, model: {name: dgl, max_parts: 20}}
      - {label: rgl-net, model: {name: rgl-net, max_parts: 20}}
      - label: vanilla-transformer
        slug: vanilla
        overrides: [model.name=vanilla-transformer, model.order_encoding=false, model.relation_encoding=false,
                    model.symmetry_encoding=false]
