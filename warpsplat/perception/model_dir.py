"""Model folders of the learned depth estimators: ``weights.pt`` (the state dict, floating tensors in
fp16) and ``card.json`` (what the model is, its settings, how it was trained, its scores).
Readers fail with a message that names the folder or file."""

from __future__ import annotations

import json
import os
from pathlib import Path

import torch

WEIGHTS_FILE = "weights.pt"
CARD_FILE = "card.json"
PACKAGED = Path(__file__).resolve().parent / "models"  # models shipped with warpsplat


def packaged_model(name: str) -> Path:
    """The folder of the shipped model ``name`` (``warpsplat/perception/models/<name>``)."""
    return PACKAGED / name


def save_model_dir(path, model: torch.nn.Module, card: dict) -> Path:
    """Write ``model``'s weights (fp16) and ``card`` (JSON) into the folder ``path`` atomically per file."""
    if not isinstance(card, dict) or "kind" not in card:
        raise ValueError("card must be a dict with a 'kind' entry")
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    state = {k: (v.detach().half() if v.is_floating_point() else v.detach()).cpu().clone()
             for k, v in model.state_dict().items()}
    card = {**card, "parameters": int(sum(p.numel() for p in model.parameters())), "weights_dtype": "float16"}
    tmp = path / (WEIGHTS_FILE + ".tmp")
    torch.save(state, tmp)
    os.replace(tmp, path / WEIGHTS_FILE)
    tmp = path / (CARD_FILE + ".tmp")
    tmp.write_text(json.dumps(card, indent=2, sort_keys=True) + "\n")
    os.replace(tmp, path / CARD_FILE)
    return path


def load_model_dir(path, kind: str) -> tuple[dict, dict]:
    """(state dict in float32, card) of the model folder ``path``, whose card must say ``kind``."""
    path = Path(path)
    if not path.is_dir():
        raise FileNotFoundError(f"model_dir {path} is not a folder (expected {WEIGHTS_FILE} and {CARD_FILE} in it)")
    card_path, weights_path = path / CARD_FILE, path / WEIGHTS_FILE
    if not card_path.is_file():
        raise FileNotFoundError(f"model_dir {path}: {card_path} is missing")
    if not weights_path.is_file():
        raise FileNotFoundError(f"model_dir {path}: {weights_path} is missing")
    try:
        card = json.loads(card_path.read_text())
    except (OSError, ValueError) as exc:
        raise ValueError(f"{card_path}: not a readable JSON card ({exc})") from exc
    if not isinstance(card, dict) or card.get("kind") != kind:
        raise ValueError(f"{card_path}: kind must be {kind!r}, got {card.get('kind') if isinstance(card, dict) else card!r}")
    try:
        state = torch.load(weights_path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many kinds on a damaged file
        raise ValueError(f"{weights_path}: not a readable weights file ({type(exc).__name__}: {exc})") from exc
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise ValueError(f"{weights_path}: must hold a state dict of tensors")
    return {k: v.float() if v.is_floating_point() else v for k, v in state.items()}, card
