"""``python -m hpr_pretrain ...`` (what ``torchrun ... -m hpr_pretrain`` launches): the ``hpr-pretrain`` CLI."""

from .cli import main

main()
