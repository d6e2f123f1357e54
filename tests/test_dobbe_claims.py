"""The claims table: a claim counts as reproduced only when the two variants' intervals separate in the paper's
direction; tables with cells show every rate with its interval and the comparison with the first row."""

from __future__ import annotations

from dobbe.claims import CLAIMS, VARIANTS, claims_table, lacks, verdict
from dobbe.experiments import rows_table


def row(name: str, **cells: tuple[int, int]) -> dict:
    return {"variant": name, "demos": 24, "train_seconds": 100.0,
            "cells": {c: {"successes": k, "episodes": n} for c, (k, n) in cells.items()}}  # fmt: skip


def test_every_claim_names_two_known_variants():
    for c in CLAIMS:
        assert c.better in VARIANTS and c.worse in VARIANTS and c.better != c.worse
    # the pretraining arms differ only by the encoder's initial weights
    a, b = VARIANTS["resnet18 honysim"], VARIANTS["resnet18 random init"]
    assert a.overrides == b.overrides and a.needs_encoder and not b.needs_encoder


def test_verdicts_follow_the_intervals():
    depth = next(c for c in CLAIMS if c.name == "depth")
    rows = {"bc rgb-d": row("bc rgb-d", hard=(40, 50), nominal=(50, 50)),
            "rgb only": row("rgb only", hard=(15, 50), nominal=(49, 50))}  # fmt: skip
    v = verdict(depth, rows)
    assert v["cells"]["hard"]["compare"] == ">" and v["cells"]["hard"]["agrees"] == "yes"
    assert v["cells"]["nominal"]["compare"] == "~" and v["cells"]["nominal"]["agrees"] == "not told apart"
    reversed_rows = {"bc rgb-d": rows["rgb only"], "rgb only": rows["bc rgb-d"]}
    assert verdict(depth, reversed_rows)["cells"]["hard"]["agrees"] == "no: the other way round"
    table = claims_table([v])
    assert (
        "| RGB-D beats RGB only | hard | bc rgb-d: 40/50 = 80 % [67, 89] | rgb only: 15/50 = 30 % [19, 44] | "
        "+50 points [+31, +64] | > | yes |" in table
    )
    assert lacks([v]) and "depth adds little" in lacks([v])[0]  # not reproduced on the nominal cell


def test_cell_tables_show_intervals_and_the_comparison_with_the_first_row():
    text = rows_table([row("bc", hard=(30, 50)), row("vinn", hard=(10, 50)), row("rgb", hard=(27, 50))])
    lines = text.splitlines()
    assert lines[0] == "| variant | demos | train (s) | hard |"
    assert lines[2].endswith("| 30/50 = 60 % [46, 72] |")
    assert lines[3].endswith("| 10/50 = 20 % [11, 33] < |") and lines[4].endswith("| 27/50 = 54 % [40, 67] ~ |")
