"""Stage 2: MoCo v3 pretraining of the ResNet home encoder (HPR) on every frame of HoNY-layout datasets.

``hpr-pretrain`` (``hpr_pretrain.cli``) trains, probes with k-NN each epoch, checkpoints with exact resume
and exports ``hpr_encoder.pt`` in the original HPR layout, which ``policy-train model.encoder_weights=...``
fine-tunes from. See ``hpr_pretrain/README.md``.
"""
