"""Model folders of the learned depth estimators: ``weights.pt`` (the state dict, floating tensors in
fp16) and ``card.json`` (:mod:`.model_card`: what the model is, its settings, how it was trained, its
scores). Readers fail with a message that names the folder or file. Every shipped model (depth and
segmentation) lives in ``warpsplat/perception/models/<name>/`` (:func:`packaged_model`)."""

from __future__ import annotations

import os
from pathlib import Path

import torch

from .model_card import CARD_FILE, check_weights, read_card, write_card
from .source_names import PACKAGED, packaged_model  # noqa: F401  (re-exported)

WEIGHTS_FILE = "weights.pt"


def save_model_dir(path, model: torch.nn.Module, card: dict) -> Path:
    """Write ``model``'s weights (fp16) and ``card`` (JSON) into the folder ``path`` atomically per file."""
    if not isinstance(card, dict) or "kind" not in card:
        raise ValueError("card must be a dict with a 'kind' entry")
    params = int(sum(p.numel() for p in model.parameters()))
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    state = {k: (v.detach().half() if v.is_floating_point() else v.detach()).cpu().clone()
             for k, v in model.state_dict().items()}
    tmp = path / (WEIGHTS_FILE + ".tmp")
    torch.save(state, tmp)
    os.replace(tmp, path / WEIGHTS_FILE)
    write_card(path, card["kind"], WEIGHTS_FILE, "float16", params, card)
    return path


def load_model_dir(path, kind: str) -> tuple[dict, dict]:
    """(state dict in float32, card) of the model folder ``path``, whose card must say ``kind``."""
    path = Path(path)
    if not path.is_dir():
        raise FileNotFoundError(f"{path}: no model folder there (expected {WEIGHTS_FILE} and {CARD_FILE} in it)")
    card = read_card(path, kind)
    weights_path = check_weights(path, card)
    try:
        state = torch.load(weights_path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many kinds on a damaged file
        raise ValueError(f"{weights_path}: not a readable weights file ({type(exc).__name__}: {exc})") from exc
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise ValueError(f"{weights_path}: must hold a state dict of tensors")
    return {k: v.float() if v.is_floating_point() else v for k, v in state.items()}, card
