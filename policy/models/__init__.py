"""Policy networks: torchvision-layout ResNets, a small CPU CNN, the Dobb-E BC head, VINN, and weight loading."""

from .bc import ACTION_DIM, ENCODERS, ActionNormalized, BCPolicy, build_encoder
from .loading import LoadReport, load_dobbe_policy, load_encoder_weights, read_checkpoint
from .resnet import ResNet, ResNetEncoder, resnet18, resnet34
from .small_cnn import SmallCNN
from .vinn import VINN

__all__ = [
    "ACTION_DIM",
    "ENCODERS",
    "ActionNormalized",
    "BCPolicy",
    "LoadReport",
    "ResNet",
    "ResNetEncoder",
    "SmallCNN",
    "VINN",
    "build_encoder",
    "load_dobbe_policy",
    "load_encoder_weights",
    "read_checkpoint",
    "resnet18",
    "resnet34",
]
