"""What a checkpoint says of where its inputs came from: the demonstrations' homes and, for a fine-tuned
encoder, the homes of the frames it was pretrained on (what the encoder file says, or nothing when it is
silent, as the paper's HPR weights are)."""

from __future__ import annotations

import json
from pathlib import Path

import torch

from nets.resnet import ResNetEncoder
from policy.context import TrainContext
from policy.provenance import of_encoder, seen_among, seen_homes
from policy.train import load_pretrained


def _homes_dataset(root: Path, task: str, homes: list[int]) -> Path:
    for h in homes:
        t = root / task / f"Home{h}" / "Env1" / f"{task}_000"
        t.mkdir(parents=True)
        (t / "metadata.json").write_text(json.dumps({"simulator": {"task": task, "home": h}}))
    return root


def _context(root: Path, encoder_provenance: dict | None) -> TrainContext:
    none = None
    return TrainContext({"data": {"root": str(root)}}, none, none, none, none, none, none, "landscape",
                        torch.device("cpu"), root, 0.0, encoder_provenance)  # fmt: skip


def test_a_pretrained_encoders_homes_travel_into_the_policy_and_count_as_seen(tmp_path, capsys):
    encoder = ResNetEncoder("resnet18")
    info = {"arch": "resnet18", "provenance": {"sim_scenes": [], "sim_homes": [{"task": "door_open", "home": 7},
                                                                                {"task": "pick_place", "home": 2}]}}  # fmt: skip
    path = tmp_path / "hpr_encoder.pt"
    torch.save({"model": {f"model.{k}": v for k, v in encoder.state_dict().items()}, "info": info}, path)
    fresh = ResNetEncoder("resnet18")
    prov = load_pretrained(fresh, str(path))
    assert all(torch.equal(fresh.state_dict()[k], v) for k, v in encoder.state_dict().items())
    assert str(path) in capsys.readouterr().err  # the load report names the file
    assert prov == {"weights": str(path), "sim_scenes": [], "sim_homes": info["provenance"]["sim_homes"]}
    payload = {"provenance": _context(_homes_dataset(tmp_path / "demos", "drawer_open", [0, 1]), prov).provenance()}
    assert [h["home"] for h in payload["provenance"]["sim_homes"]] == [0, 1]  # the demonstrations' own
    assert seen_homes(payload) == {"demonstrations": [0, 1], "encoder": [2, 7]}  # any task's home counts
    assert seen_among(seen_homes(payload), [1, 7, 1000]) == {"demonstrations": [1], "encoder": [7]}
    assert seen_among(seen_homes(payload), [1000]) == {}


def test_an_encoder_file_that_does_not_say_is_unknown_and_a_policy_without_one_has_no_encoder_entry(tmp_path):
    assert of_encoder({"model": {}}, "hpr.pt") == {"weights": "hpr.pt"}  # no sim_homes: not "saw none"
    assert of_encoder({"model": {}, "info": {"arch": "resnet34"}}, "hpr.pt") == {"weights": "hpr.pt"}
    root = _homes_dataset(tmp_path / "demos", "drawer_open", [3])
    prov = _context(root, None).provenance()
    assert "encoder" not in prov and seen_homes({"provenance": prov}) == {"demonstrations": [3], "encoder": []}
