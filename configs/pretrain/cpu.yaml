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
  temperature: 0.2    # with tiny batches a sharper softmax learns faster than the paper's 1.0

optim:
  name: lars
  base_lr: 1.2
  warmup_epochs: 1

eval:
  max_bank: 1500
  max_queries: 500
  batch_size: 128

checkpoint:
  keep_every_epochs: 0
