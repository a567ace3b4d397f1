"""One card format for every model folder: the shipped ones are in it, earlier cards read as it, and
errors name the file."""

import json

import pytest

from warpsplat.perception.model_card import (CARD_FILE, CARD_FORMAT, KINDS, check_weights, read_card, sha256,
                                             update_card, write_card)
from warpsplat.perception.model_dir import PACKAGED


def test_every_shipped_model_has_a_card_of_the_one_format():
    folders = sorted(p for p in PACKAGED.iterdir() if p.is_dir() and not p.name.startswith("__"))
    assert {p.name for p in folders} >= {"manet", "raft-stereo", "mono-small"}
    for folder in folders:
        raw = json.loads((folder / CARD_FILE).read_text())
        assert raw["format"] == CARD_FORMAT and raw["kind"] in KINDS, folder
        card = read_card(folder, raw["kind"])
        weights = check_weights(folder, card)  # the checksum of the shipped file matches its card
        assert card["weights"]["bytes"] == weights.stat().st_size and card["weights"]["parameters"] > 0


def test_write_read_update_and_errors(tmp_path):
    (tmp_path / "w.bin").write_bytes(b"0123456789")
    card = write_card(tmp_path, "raft-stereo", "w.bin", "float16", 5, {"config": {"a": (1, 2)}, "kind": "ignored"})
    assert card["weights"] == {"file": "w.bin", "dtype": "float16", "bytes": 10, "sha256": sha256(tmp_path / "w.bin"),
                               "parameters": 5}
    assert read_card(tmp_path, "raft-stereo")["config"] == {"a": [1, 2]} and card["kind"] == "raft-stereo"
    assert update_card(tmp_path, "raft-stereo", note="x")["note"] == "x"
    assert read_card(tmp_path / CARD_FILE, "raft-stereo")["note"] == "x"
    with pytest.raises(ValueError, match=f"{CARD_FILE}.*kind must be 'segmentation'"):
        read_card(tmp_path, "segmentation")
    (tmp_path / "w.bin").write_bytes(b"0123456780")
    with pytest.raises(ValueError, match="w.bin.*corrupt"):
        check_weights(tmp_path, card)
    (tmp_path / "w.bin").unlink()
    with pytest.raises(FileNotFoundError, match="w.bin"):
        check_weights(tmp_path, card)
    (tmp_path / CARD_FILE).write_text(json.dumps({**card, "version": 7}))
    with pytest.raises(ValueError, match=f"{CARD_FILE}.*version"):
        read_card(tmp_path, "raft-stereo")
    (tmp_path / CARD_FILE).unlink()
    with pytest.raises(FileNotFoundError, match=CARD_FILE):
        read_card(tmp_path, "raft-stereo")


def test_cards_of_the_earlier_formats_read_as_this_one(tmp_path):
    seg = {"format": "warpsplat-segmentation-model", "version": 1, "arch": "manet", "encoder": "e", "num_classes": 6,
           "weights": {"file": "model.safetensors", "dtype": "float16", "sha256": "ab", "parameters": 3}}
    (tmp_path / CARD_FILE).write_text(json.dumps(seg))
    card = read_card(tmp_path, "segmentation")
    assert card["format"] == CARD_FORMAT and card["kind"] == "segmentation" and card["weights"] == seg["weights"]
    depth = {"kind": "raft-stereo", "parameters": 9, "weights_dtype": "float16", "config": {}}
    (tmp_path / CARD_FILE).write_text(json.dumps(depth))
    card = read_card(tmp_path, "raft-stereo")
    assert card["weights"] == {"file": "weights.pt", "dtype": "float16", "parameters": 9, "sha256": None}
    assert "parameters" not in card and "weights_dtype" not in card
