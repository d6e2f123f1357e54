# Fine-tuning on a CPU budget (2 cores): a small CNN at 96x96 RGB-D, decoded-frame caches,
# few epochs. `policy-train --config-name cpu data.root=ROOT out_dir=DIR`.
defaults:
  - _self_

method: bc            # bc | vinn
task: null            # Task folder name filter; null: every trajectory under data.root
out_dir: runs/policy/${now:%Y-%m-%d_%H-%M-%S}

data:
  root: ???
  k: 8                # frames spanned by one action (30 fps / 8 = 3.75 Hz)
  val_fraction: 0.1   # used only when the dataset has no <Env>_val folders
  seed: 0
  cache_dir: null     # null: decoded-frame caches beside each trajectory

model:
  encoder: small_cnn  # resnet18 | resnet34 | small_cnn
  use_depth: true
  encoder_weights: null   # an HPR encoder file ({"model": {"model.conv1.weight", ...}}) or null
  vinn_k: 5

preprocess:
  image_size: 96

augment:              # per-sample, on the batch (policy.preprocess.AugmentConfig)
  hue: 0.0            # hue jitter is half the augmentation cost on CPU; brightness/contrast/saturation stay

train:
  epochs: 10
  batch_size: 64
  lr: 1.0e-3
  weight_decay: 1.5e-6
  warmup_epochs: 1
  num_workers: 0
  seed: 0
  device: auto        # auto | cpu | cuda
  amp: true           # on CUDA only
  resume: null        # path to a last.pt to continue from

gripper_threshold: 0.5

hydra:
  run:
    dir: ${out_dir}
  output_subdir: .hydra
  job:
    chdir: false
