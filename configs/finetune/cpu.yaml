# Fine-tuning on a CPU budget (2 cores): a small CNN at 96x96 RGB-D, decoded-frame caches, few epochs.
# `policy-train --config-name cpu data.root=ROOT out_dir=DIR`. Every setting and its default is in
# policy/config.py (the paper's recipe); this preset lists only what differs.
defaults:
  - finetune_schema
  - augment: another_day  # another_day (best measured on another day, docs/results.md) | paper (configs/finetune/augment/)
  - method: bc        # bc | chunk | vinn (policy/policies/); method.k=3 sets a kind's own option
  - _self_

model:
  encoder: small_cnn

preprocess:
  image_size: 96

augment:
  hue: 0.0            # hue jitter is half the augmentation cost on CPU; brightness/contrast/saturation stay

train:
  epochs: 10
  batch_size: 64
  lr: 1.0e-3
  warmup_epochs: 1
  num_workers: 0

hydra:
  run:
    dir: ${out_dir}
  output_subdir: .hydra
  job:
    chdir: false
