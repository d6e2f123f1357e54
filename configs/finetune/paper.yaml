# The paper's recipe (Dobb-E, "Policy Learning"): ResNet34 at 224, 50 epochs, batch 256, Adam lr 3e-5,
# weight decay 1.5e-6, warmup + cosine, nothing frozen: the defaults of policy/config.py. Hours on a CPU;
# minutes on a GPU.
defaults:
  - finetune_schema
  - augment: paper   # paper | another_day (configs/finetune/augment/)
  - method: bc
  - _self_

hydra:
  run:
    dir: ${out_dir}
  output_subdir: .hydra
  job:
    chdir: false
