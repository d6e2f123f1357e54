"""Stage placeholder: see the open issue for hpr_pretrain; nothing is implemented here yet."""
