"""Shipping a retrained model: only where it beats the shipped one on every unseen set, nothing lost."""

import json
from pathlib import Path

import pytest
import torch
from seg_helpers import tiny_model_kwargs

from warpsplat.perception.model_card import CARD_FILE, read_card, sha256
from warpsplat.perception.segmentation.model import WEIGHTS_FILE, SegmentationModel
from warpsplat.perception.shipping import compare, lineage, ship

INFO = {"device": "test GPU", "minutes": 1.0, "what": "a test", "how_to_retrain": ["pytest"]}


def _model(folder, seed, **card):
    torch.manual_seed(seed)
    SegmentationModel(**tiny_model_kwargs("manet")).save(folder, **card)
    return folder


def _bench(path, rows):
    """A bench-seg JSON of rows {model_dir: mean_iou} (the fields shipping reads, as bench-seg writes them)."""
    path.write_text(json.dumps({"meta": {}, "rows": [{"model": str(d), "model_dir": str(d), "mean_iou": v}
                                                     for d, v in rows.items()]}))
    return path


@pytest.fixture
def folders(tmp_path):
    shipped = _model(tmp_path / "models" / "manet", 0, shipped={"what": "the first"},
                     previous_card={"shipped": {"what": "the zeroth"}, "validation": {"mean_iou": 0.5}})
    new = _model(tmp_path / "runs" / "seg", 1, validation={"mean_iou": 0.8})
    return shipped, new


def test_a_better_model_replaces_the_shipped_files_and_the_card_keeps_its_lineage(folders, tmp_path):
    shipped, new = folders
    benches = {"paper": _bench(tmp_path / "a.json", {shipped: 0.70, new: 0.79}),
               "demo": _bench(tmp_path / "b.json", {shipped: 0.68, new: 0.77})}
    card = ship(new, shipped, "segmentation", benches, INFO)
    assert sha256(shipped / WEIGHTS_FILE) == sha256(new / WEIGHTS_FILE)
    on_disk = read_card(shipped / CARD_FILE, "segmentation")
    assert on_disk == json.loads(json.dumps(card))
    assert on_disk["shipped"] == INFO and on_disk["validation"] == {"mean_iou": 0.8}
    assert on_disk["unseen"]["paper"]["previous"]["mean_iou"] == 0.70
    assert on_disk["unseen"]["demo"]["this"]["mean_iou"] == 0.77
    assert [e["shipped"]["what"] for e in on_disk["lineage"]] == ["the first", "the zeroth"]
    assert "previous_card" not in on_disk
    SegmentationModel.load(shipped)  # the folder loads: weights and card agree
    assert sorted(p.name for p in shipped.parent.iterdir()) == ["manet"]  # no temporary folder left


def test_a_model_that_loses_on_one_set_ships_nothing(folders, tmp_path):
    shipped, new = folders
    before = {p.name: p.read_bytes() for p in shipped.iterdir()}
    benches = {"paper": _bench(tmp_path / "a.json", {shipped: 0.70, new: 0.79}),
               "demo": _bench(tmp_path / "b.json", {shipped: 0.68, new: 0.68})}
    with pytest.raises(ValueError, match=r"b\.json: the new model does not beat the shipped one on 'demo'"):
        ship(new, shipped, "segmentation", benches, INFO)
    assert {p.name: p.read_bytes() for p in shipped.iterdir()} == before


def test_a_bench_without_both_models_or_no_bench_is_refused(folders, tmp_path):
    shipped, new = folders
    with pytest.raises(ValueError, match=r"c\.json: needs one row of the shipped model"):
        ship(new, shipped, "segmentation", {"x": _bench(tmp_path / "c.json", {new: 0.9})}, INFO)
    with pytest.raises(ValueError, match="no bench JSON"):
        ship(new, shipped, "segmentation", {}, INFO)
    with pytest.raises(ValueError, match="kind"):  # a card of another kind: read_card names it
        ship(new, shipped, "raft-stereo", {"x": tmp_path / "c.json"}, INFO)


def test_depth_rows_are_matched_by_their_method_and_the_references_kept(tmp_path):
    rows = [{"method": "sgbm", "delta1_all": 0.84}, {"method": "raft:warpsplat/perception/models/raft-stereo",
                                                      "delta1_all": 0.835}, {"method": "raft:runs/raft", "delta1_all": 0.918}]
    path = tmp_path / "d.json"
    path.write_text(json.dumps({"meta": {}, "rows": rows}))
    c = compare(path, Path("warpsplat/perception/models/raft-stereo"), "raft-stereo", Path("runs/raft"))
    assert c["previous"]["delta1_all"] == 0.835
    assert c["this"]["delta1_all"] == 0.918 and c["reference"]["sgbm"]["delta1_all"] == 0.84


def test_lineage_reads_nested_and_listed_predecessors():
    card = {"shipped": {"what": "3"}, "lineage": [{"shipped": {"what": "2"}}, {"shipped": {"what": "1"}}]}
    assert [e["shipped"]["what"] for e in lineage(card)] == ["3", "2", "1"]


def test_the_script_adds_the_learning_curve_and_a_dry_run_writes_nothing(folders, tmp_path, capsys):
    from benchmark_scripts import load_script

    shipped, new = folders
    history = [{"epoch": e, "val_mean_iou": 0.5 + e / 100, "val_iou": {"rock": e / 100}, "images_per_s": 300.0}
               for e in range(1, 31)]
    (new / "history.json").write_text(json.dumps({"config": {}, "best": {}, "history": history}))
    before = {p.name: p.read_bytes() for p in shipped.iterdir()}
    script = load_script("ship_model")
    rc = script.main([str(new), "--kind", "segmentation", "--into", str(shipped), "--device", "test GPU",
                      "--minutes", "1", "--what", "a test", "--history", str(new / "history.json"), "--dry-run",
                      "--bench", f"paper a=b={_bench(tmp_path / 'a.json', {shipped: 0.7, new: 0.8})}"])
    assert rc == 0 and {p.name: p.read_bytes() for p in shipped.iterdir()} == before
    card = json.loads(capsys.readouterr().out.split("\n  paper a=b:")[0])
    curve = card["shipped"]["curve"]
    assert curve["points"][0] == [1, 0.51, 0.01, 300.0] and curve["points"][-1][0] == 30
    assert len(curve["points"]) == script.CURVE_POINTS and "paper a=b" in card["unseen"]
    assert script.main([str(new), "--kind", "segmentation", "--into", str(shipped), "--device", "d", "--minutes",
                        "1", "--what", "w", "--bench", f"x={_bench(tmp_path / 'b.json', {shipped: 0.9, new: 0.8})}"]) == 1
    assert "does not beat" in capsys.readouterr().err


def test_the_new_row_must_be_the_new_model_and_a_nan_score_loses(folders, tmp_path):
    shipped, new = folders
    other = tmp_path / "runs" / "other"
    with pytest.raises(ValueError, match="one of the new model"):  # a bench of another model ships nothing
        ship(new, shipped, "segmentation", {"x": _bench(tmp_path / "a.json", {shipped: 0.7, other: 0.9})}, INFO)
    # the bench ran the new model from another folder (the GPU machine's runs/seg): named per set
    card = ship(new, shipped, "segmentation", {"x": _bench(tmp_path / "b.json", {shipped: 0.7, other: 0.9})},
                INFO, dry_run=True, rows={"x": other})
    assert card["unseen"]["x"]["this"]["model_dir"] == str(other)
    with pytest.raises(ValueError, match="rows names sets no bench gives: y"):
        ship(new, shipped, "segmentation", {"x": tmp_path / "b.json"}, INFO, rows={"y": other})
    with pytest.raises(ValueError, match="does not beat"):
        ship(new, shipped, "segmentation", {"x": _bench(tmp_path / "c.json", {shipped: 0.7, new: float("nan")})}, INFO)


def test_a_swap_cut_off_between_its_renames_is_undone_at_the_next_call(folders, tmp_path):
    shipped, new = folders
    before = {p.name: p.read_bytes() for p in shipped.iterdir()}
    shipped.rename(shipped.with_name("manet.previous"))  # killed after the first rename
    (shipped.parent / "manet.shipping").mkdir()
    with pytest.raises(ValueError, match="does not beat"):  # the call restores, then refuses as usual
        ship(new, shipped, "segmentation", {"x": _bench(tmp_path / "a.json", {shipped: 0.9, new: 0.8})}, INFO)
    assert {p.name: p.read_bytes() for p in shipped.iterdir()} == before
    assert sorted(p.name for p in shipped.parent.iterdir()) == ["manet"]
