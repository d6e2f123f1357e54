"""The original gripper labeler's arithmetic, here without torch so that the converter's command line can name
the choices without importing it (``gripper.original`` runs them).

``fp32`` gives the original's openings (within 1e-5 of its network in torch). ``bf16`` runs the network in
bfloat16: its openings may differ from fp32's by up to ``BF16_OPENING_BOUND`` (openings run 0..1), a hundredth of
the range and a fraction of a trained labeler's own error (its validation RMSE, reported beside this bound in
docs/benchmarks.md, where ``bench/bench_convert.py`` checks the bound on a trained labeler of that layout).
"""

LABELER_PRECISIONS = ("fp32", "bf16")
BF16_OPENING_BOUND = 0.01
