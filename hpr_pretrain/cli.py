"""``hpr-pretrain``: MoCo v3 pretraining of the home encoder (HPR) on one or more HoNY dataset roots.

    hpr-pretrain data.roots=[data/] epochs=60 out_dir=runs/hpr                  # paper-like (configs/pretrain/default.yaml)
    hpr-pretrain --config-name cpu data.roots=[data/] epochs=2 out_dir=runs/hpr_cpu
    torchrun --nproc-per-node 8 -m hpr_pretrain data.roots=[data/] out_dir=runs/hpr

Hydra app (configs in ``configs/pretrain/``, any key overridable); the resolved config goes to
``out_dir/.hydra/`` (rank 0). The last stdout line is a JSON summary.
"""

from __future__ import annotations

import json
import os
import sys

from configs import config_dir

from .config import PretrainConfig
from .memory import MemoryBudgetExceeded
from .train import run

CONFIG_DIR = str(config_dir("pretrain"))


def main() -> None:
    import hydra
    from omegaconf import OmegaConf

    @hydra.main(config_path=CONFIG_DIR, config_name="default", version_base=None)
    def _app(cfg) -> None:
        try:
            summary = run(PretrainConfig.from_dict(OmegaConf.to_container(cfg, resolve=True)))
        except MemoryBudgetExceeded as e:
            print(f"hpr-pretrain: {e}", file=sys.stderr)
            sys.exit(2)
        if int(os.environ.get("RANK", "0")) == 0:
            print(json.dumps(summary))

    _app()


if __name__ == "__main__":
    main()
