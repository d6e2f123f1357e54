# A CPU budget (2 cores): ResNet18 at 64 px from 64 px frame caches, small MLPs, batch 64, a few epochs.
# Shows the representation improving over random init (k-NN) in minutes; not a paper-quality encoder.
#   hpr-pretrain --config-name cpu data.roots=[ROOT] epochs=2 out_dir=DIR
defaults:
  - default
  - _self_

out_dir: runs/hpr_cpu/${now:%Y-%m-%d_%H-%M-%S}
epochs: 5
batch_size: 64
image_size: 64

data:
  cache_size: 64
  num_workers: 0      # 2 cores: reading memory maps in the main process is cheaper than workers

model:
  arch: resnet18
  mlp_hidden: 1024
  dim: 128
  temperature: 0.2    # MoCo v3 uses 0.2 for ViT and 1.0 for large-batch ResNets; not tuned here

optim:               # AdamW learns faster than LARS in few steps with small batches (measured: loss 2.82 vs
  name: adamw         # 3.31 after 2 epochs on 20 sim demos); lr = 4e-3 * 64 / 256 = 1e-3
  base_lr: 4.0e-3
  weight_decay: 1.0e-4
  warmup_epochs: 0.25

eval:
  max_bank: 1500
  max_queries: 500
  batch_size: 128

checkpoint:
  keep_every_epochs: 0
