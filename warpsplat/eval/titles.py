"""What a figure's title calls a run: its sources in a reader's words ("SGBM depth, MANet labels"), not
the folder name the grid gives it (``depth-sgbm_seg-manet``)."""

from __future__ import annotations

from pathlib import Path

SOURCE_WORDS = {"gt": "ground-truth", "sgbm": "SGBM", "bm": "block-matching", "raft": "RAFT-Stereo",
                "manet": "MANet"}
PREFIX_WORDS = {"raft": "RAFT-Stereo", "mono": "monocular"}  # 'raft:DIR', 'mono:small' / 'mono:DIR'


def source_words(name: str) -> str:
    """A depth or semantic source's registered name in words: 'sgbm' -> 'SGBM', 'mono:small' ->
    'monocular (small)', 'model:runs/seg/manet' -> 'model manet'; an unknown name stays as it is."""
    if name in SOURCE_WORDS:
        return SOURCE_WORDS[name]
    kind, _, arg = name.partition(":")
    if kind in PREFIX_WORDS and arg:
        return f"{PREFIX_WORDS[kind]} ({Path(arg).name or arg})"
    if kind == "model" and arg:
        return f"model {Path(arg).name or arg}"
    return name


def sources_title(depth_source: str, semantic_source: str) -> str:
    """'SGBM depth, MANet labels' for ``("sgbm", "manet")``."""
    return f"{source_words(depth_source)} depth, {source_words(semantic_source)} labels"


def run_title(settings: dict, fallback: str = "") -> str:
    """The title of a run from its ``run.json`` settings (its sources); ``fallback`` without them."""
    depth, semantics = settings.get("depth_source"), settings.get("semantic_source")
    return sources_title(depth, semantics) if depth and semantics else fallback


def titled(title: str, what: str) -> str:
    """A figure's title: what it shows, after the run's title where there is one."""
    return f"{title}: {what}" if title else what
