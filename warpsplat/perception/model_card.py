"""The one card format of warpsplat's model folders (segmentation, RAFT-Stereo, monocular depth).

``card.json`` beside the weights::

    {"format": "warpsplat-model", "version": 1, "kind": "segmentation" | "raft-stereo" | "mono-depth",
     "weights": {"file", "dtype", "bytes", "sha256", "parameters"},
     ...what the kind adds (its config), "training", "validation", "test", notes}

:func:`write_card` fills in the ``weights`` block from the file and writes atomically; :func:`read_card`
checks format, version, kind and the weights block, and :func:`check_weights` the file's SHA-256;
errors name the file. Cards written before this format (the segmentation model's
``warpsplat-segmentation-model`` v1, the depth models' ``kind`` + ``weights_dtype`` cards) are read
as this format (:func:`upgrade`).
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

CARD_FILE = "card.json"
CARD_FORMAT = "warpsplat-model"
CARD_VERSION = 1
KINDS = ("segmentation", "raft-stereo", "mono-depth")
_LEGACY_WEIGHTS = {"raft-stereo": "weights.pt", "mono-depth": "model.safetensors"}  # older depth cards


def sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _json_default(x):
    if isinstance(x, (tuple, Path)):
        return list(x) if isinstance(x, tuple) else str(x)
    if hasattr(x, "item"):
        return x.item()
    raise TypeError(f"{type(x).__name__} is not JSON serialisable")


def write_json_atomic(path: Path, doc: dict) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(doc, indent=2, sort_keys=True, default=_json_default) + "\n")
    os.replace(tmp, path)


def write_card(folder, kind: str, weights_file: str, dtype: str, parameters: int, fields: dict) -> dict:
    """Write ``folder/card.json`` for the weights already in ``folder/weights_file``; returns the card."""
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    folder = Path(folder)
    weights = folder / weights_file
    card = {k: v for k, v in fields.items() if k not in ("format", "version", "kind", "weights")}
    card = {"format": CARD_FORMAT, "version": CARD_VERSION, "kind": kind,
            "weights": {"file": weights_file, "dtype": dtype, "bytes": weights.stat().st_size,
                        "sha256": sha256(weights), "parameters": int(parameters)}, **card}
    write_json_atomic(folder / CARD_FILE, card)
    return card


def upgrade(card: dict) -> dict:
    """A card of an earlier format as this one (unchanged if it already is)."""
    if card.get("format") == "warpsplat-segmentation-model" and card.get("version") == 1:
        return {**card, "format": CARD_FORMAT, "version": CARD_VERSION, "kind": "segmentation"}
    if "format" not in card and card.get("kind") in _LEGACY_WEIGHTS and "weights" not in card:
        rest = {k: v for k, v in card.items() if k not in ("parameters", "weights_dtype")}
        return {**rest, "format": CARD_FORMAT, "version": CARD_VERSION,
                "weights": {"file": _LEGACY_WEIGHTS[card["kind"]], "dtype": card.get("weights_dtype"),
                            "parameters": card.get("parameters"), "sha256": None}}
    return card


def read_card(path, kind: str) -> dict:
    """The card at ``path`` (a folder or its ``card.json``), checked to be of ``kind``."""
    path = Path(path)
    if path.is_dir() or path.name != CARD_FILE:
        path = path / CARD_FILE
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no model card there")
    try:
        card = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: not a readable JSON card ({exc})") from exc
    if not isinstance(card, dict):
        raise ValueError(f"{path}: not a model card (a JSON object)")
    card = upgrade(card)
    if card.get("format") != CARD_FORMAT:
        raise ValueError(f"{path}: format must be {CARD_FORMAT!r}, got {card.get('format')!r}")
    if card.get("version") != CARD_VERSION:
        raise ValueError(f"{path}: version must be {CARD_VERSION}, got {card.get('version')!r}")
    if card.get("kind") != kind:
        raise ValueError(f"{path}: kind must be {kind!r}, got {card.get('kind')!r}")
    w = card.get("weights")
    if not isinstance(w, dict) or not isinstance(w.get("file"), str) or not (
            w.get("sha256") is None or isinstance(w.get("sha256"), str)):
        raise ValueError(f"{path}: 'weights' must name its 'file' and 'sha256'")
    return card


def check_weights(folder, card: dict) -> Path:
    """The weights file of ``card`` in ``folder``, present and matching the card's SHA-256 (when the
    card has one); errors name the file."""
    path = Path(folder) / card["weights"]["file"]
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no weights file there")
    if card["weights"].get("sha256") is not None and sha256(path) != card["weights"]["sha256"]:
        raise ValueError(f"{path}: corrupt or truncated (SHA-256 differs from the card's)")
    return path


def update_card(folder, kind: str, **fields) -> dict:
    """Add ``fields`` to the card of a saved model folder (weights untouched); returns the card."""
    card = read_card(folder, kind)
    card.update(fields)
    write_json_atomic(Path(folder) / CARD_FILE, card)
    return card
