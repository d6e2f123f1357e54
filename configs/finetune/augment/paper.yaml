# The paper's augmentation (crop near the full frame, colour jitter 0.4, grayscale 0.15, blur 0.15): the
# defaults of policy.augment.AugmentConfig, nothing of "another day" on.
{}
