"""Shipping a retrained model: it replaces the shipped folder only where it beats it on unseen sets.

A training campaign (``benchmarks/train_campaign.sh``) brings back a model folder and the bench JSONs
(``bench-seg`` / ``bench-depth``) that scored it beside the shipped model on scenes no training used.
:func:`ship` compares the two rows of every set on the kind's headline score (higher is better),
refuses with one line naming the set where the new model is not better, and else replaces the
shipped folder's files (the weights and what else it holds, from the new folder where that has them)
and writes a card that says what shipped (device, minutes, data, how to retrain), the scores of both
on every set, and the lineage: each earlier shipped card's summary, newest first. The swap is two
renames; one cut off between them is undone at the next call (:func:`restore_interrupted`).
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path
from typing import Optional

from .model_card import CARD_FILE, check_weights, read_card, write_json_atomic

HEADLINE = {"segmentation": "mean_iou", "raft-stereo": "delta1_all", "mono-depth": "delta1_all"}
SUMMARY_KEYS = ("shipped", "unseen", "weights", "validation")  # what the lineage keeps of a card
REFERENCE_METHODS = ("sgbm", "bm", "gt")  # depth rows kept beside the two models, for scale


def row_model(row: dict) -> Optional[str]:
    """The model folder a bench row scored: ``model_dir`` (bench-seg) or ``raft:DIR`` / ``mono:DIR``
    (bench-depth); None for a method without a folder (sgbm, bm, gt)."""
    if "model_dir" in row:
        return row["model_dir"]
    method = row.get("method", "")
    return method.split(":", 1)[1] if ":" in method else None


def _same(a: str, b: Path) -> bool:
    return Path(a).resolve() == b.resolve()  # relative paths: from the working directory


def compare(bench_path: Path, shipped: Path, kind: str, new: Path) -> dict:
    """The shipped model's row, the new model's row and the reference rows of one bench JSON; ``new``:
    the new model's folder as the bench named it (it may have run elsewhere, e.g. ``runs/seg`` on the
    GPU machine)."""
    rows = json.loads(Path(bench_path).read_text())["rows"]
    key = HEADLINE[kind]
    models = [(row_model(r), r) for r in rows]
    old = [r for m, r in models if m is not None and _same(m, shipped)]
    this = [r for m, r in models if m is not None and _same(m, new)]
    if len(old) != 1 or len(this) != 1:
        raise ValueError(f"{bench_path}: needs one row of the shipped model ({shipped}) and one of the new "
                         f"model ({new}), found {len(old)} and {len(this)}")
    for r in (old[0], this[0]):
        if r.get(key) is None:
            raise ValueError(f"{bench_path}: row {row_model(r)} has no {key!r} score")
    refs = {r["method"]: r for r in rows if r.get("method") in REFERENCE_METHODS}
    return {"previous": old[0], "this": this[0], **({"reference": refs} if refs else {})}


def restore_interrupted(shipped: Path) -> bool:
    """Put back ``shipped`` from the ``.previous`` copy a shipping cut off between its two renames left
    (True), and drop a half-written ``.shipping`` folder."""
    old, tmp = shipped.with_name(shipped.name + ".previous"), shipped.with_name(shipped.name + ".shipping")
    restored = not shipped.exists() and old.is_dir()
    if restored:
        os.replace(old, shipped)
    shutil.rmtree(tmp, ignore_errors=True)
    return restored


def _summary(card: dict) -> dict:
    return {k: card[k] for k in SUMMARY_KEYS if k in card}


def lineage(card: dict) -> list:
    """The summaries of ``card`` and of the cards before it, newest first (an older card nests its
    predecessor as ``previous_card``; a newer one lists them as ``lineage``)."""
    entries, c = [], card
    while c is not None:
        entries.append(_summary(c))
        entries.extend(c.get("lineage", []))
        c = c.get("shipped", {}).get("previous_card") or c.get("previous_card")
    return [e for e in entries if e]


def ship(new: Path, shipped: Path, kind: str, benches: dict, shipped_info: dict, force: bool = False,
         dry_run: bool = False, rows: Optional[dict] = None) -> dict:
    """Copy the model folder ``new`` over ``shipped`` if it beats it on every set of ``benches``
    ({set name: bench JSON path}; ``rows``: {set name: the new model's folder as that bench named it},
    default ``new``); ``shipped_info`` (device, minutes, what, data, how_to_retrain) goes into the
    card's ``shipped``. Returns the new card; raises ValueError naming the set it loses on (a NaN score
    loses)."""
    new, shipped = Path(new), Path(shipped)
    restore_interrupted(shipped)
    card, old_card = read_card(new / CARD_FILE, kind), read_card(shipped / CARD_FILE, kind)
    weights = check_weights(new, card)
    if not benches:
        raise ValueError("no bench JSON given: a model ships only on unseen scores (--bench NAME=PATH)")
    key = HEADLINE[kind]
    rows = rows or {}
    unknown = set(rows) - set(benches)
    if unknown:
        raise ValueError(f"rows names sets no bench gives: {', '.join(sorted(unknown))}")
    unseen = {name: compare(Path(path), shipped, kind, Path(rows.get(name, new))) for name, path in benches.items()}
    for name, c in unseen.items():
        if not c["this"][key] > c["previous"][key] and not force:
            raise ValueError(f"{benches[name]}: the new model does not beat the shipped one on {name!r} "
                             f"({key} {c['this'][key]:.4f} against {c['previous'][key]:.4f}); nothing shipped")
    doc = {**card, "shipped": dict(shipped_info), "unseen": unseen, "lineage": lineage(old_card)}
    doc.pop("previous_card", None)
    if not dry_run:
        tmp = shipped.with_name(shipped.name + ".shipping")
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir()
        for name in {weights.name} | {f.name for f in shipped.iterdir() if f.is_file()} - {CARD_FILE}:
            shutil.copy2(new / name if (new / name).is_file() else shipped / name, tmp / name)
        write_json_atomic(tmp / CARD_FILE, doc)
        check_weights(tmp, read_card(tmp / CARD_FILE, kind))
        old = shipped.with_name(shipped.name + ".previous")
        shutil.rmtree(old, ignore_errors=True)
        os.replace(shipped, old)
        os.replace(tmp, shipped)
        shutil.rmtree(old)
    return doc
