"""Save and load a RAFT-Stereo model folder (weights fp16 + card, :mod:`..model_dir`)."""

from __future__ import annotations

import torch

from ..model_dir import load_model_dir, save_model_dir
from .config import RaftStereoConfig
from .model import RAFTStereo

KIND = "raft-stereo"


def save(model: RAFTStereo, path, card: dict | None = None):
    """Write ``model`` into the folder ``path``; ``card`` adds training notes and scores."""
    if not isinstance(model, RAFTStereo):
        raise TypeError(f"model must be a RAFTStereo, got {type(model).__name__}")
    return save_model_dir(path, model, {**(card or {}), "kind": KIND, "config": model.cfg.as_dict()})


def load(path, device="cpu") -> tuple[RAFTStereo, dict]:
    """(model in eval mode on ``device``, card) of the folder ``path``."""
    state, card = load_model_dir(path, KIND)
    try:
        cfg = RaftStereoConfig.from_dict(card.get("config"))
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{path}/card.json: bad 'config' ({exc})") from exc
    model = RAFTStereo(cfg)
    try:
        model.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        raise ValueError(f"{path}/weights.pt does not fit the card's config: {exc}") from exc
    return model.to(torch.device(device)).eval(), card
