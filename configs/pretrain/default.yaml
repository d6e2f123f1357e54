# HPR pretraining as in the paper (formats.md section 5): MoCo v3, ResNet34 at 224, 60 epochs, batch 800
# (global, over all ranks), LARS with base lr 0.6 x batch/256, weight decay 1e-6, temperature 1.0,
# momentum 0.99 -> 1 (cosine), projector/predictor hidden 4096, out 256. GPU-sized: hours on GPUs,
# far too slow on a CPU (use --config-name cpu there).
#   hpr-pretrain data.roots=[ROOT,...] epochs=E out_dir=DIR
#   torchrun --nproc-per-node 8 -m hpr_pretrain data.roots=[ROOT] out_dir=DIR
defaults:
  - _self_

out_dir: runs/hpr/${now:%Y-%m-%d_%H-%M-%S}
epochs: 60
batch_size: 800       # global; each of N ranks takes batch_size / N
image_size: 224
seed: 0
device: auto          # auto | cpu | cuda
amp: true             # bf16 autocast on CUDA
threads: 0            # CPU intra-op threads per process (0: one per core; 1 is faster on a busy machine)
resume: null          # null | auto (out_dir/last.pt if present) | a checkpoint path
max_steps: 0          # > 0: stop after this many steps (smoke runs)
memory_check: true    # estimate per-rank memory first; stop with what to lower when the run cannot fit

data:
  roots: ???          # one or more dataset roots in the HoNY layout
  task: null          # Task folder names to use (null: all)
  cache_dir: null     # null: decoded-frame caches in <trajectory>/.cache (shared with policy-train)
  cache_size: 256     # cached frame side; 256 = the stored video frames
  num_workers: 6      # DataLoader workers per rank (they only read memory maps)
  holdout_fraction: 0.1

model:
  arch: resnet34      # resnet18 | resnet34
  mlp_hidden: 4096
  dim: 256
  temperature: 1.0
  momentum: 0.99
  sync_bn: true       # multi-GPU: SyncBatchNorm as MoCo v3

optim:
  name: lars          # lars | adamw (e.g. optim.name=adamw optim.base_lr=1.5e-4 optim.weight_decay=0.1)
  base_lr: 0.6
  weight_decay: 1.0e-6
  momentum: 0.9
  trust_coefficient: 0.001
  betas: [0.9, 0.999]
  warmup_epochs: 10

augment:              # per sample, per view (view 1, view 2)
  crop_scale: [0.6, 1.0]
  crop_ratio: [0.75, 1.3333333]
  jitter: [0.4, 0.4, 0.2, 0.1]
  jitter_p: 0.8
  grayscale_p: 0.2
  blur_sigma: [0.1, 2.0]
  blur_p: [1.0, 0.1]
  solarize_p: [0.0, 0.2]

eval:                 # k-NN probe on held-out frames, each epoch
  label: auto         # task | trajectory | auto
  k: 20
  temperature: 0.07
  max_bank: 5000
  max_queries: 2000
  every_epochs: 1
  batch_size: 256

checkpoint:
  every_steps: 0      # also save last.pt every N steps (0: at epoch ends)
  keep_every_epochs: 10

hydra:
  run:
    dir: ${out_dir}
  output_subdir: .hydra
  job:
    chdir: false
