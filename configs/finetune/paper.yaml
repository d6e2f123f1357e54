# The paper's recipe (Dobb-E, "Policy Learning"): ResNet34 at 224, 50 epochs, batch 256,
# Adam lr 3e-5, weight decay 1.5e-6, warmup + cosine, nothing frozen. Hours on a CPU; minutes on a GPU.
defaults:
  - cpu
  - _self_

model:
  encoder: resnet34

preprocess:
  image_size: 224

augment:
  hue: 0.1

train:
  epochs: 50
  batch_size: 256
  lr: 3.0e-5
  warmup_epochs: 2
  num_workers: 4
