"""The names of the depth and semantic sources (the ``--depth`` and ``--semantics`` values) and their
checks, apart from the sources themselves, so that the command line parses them without torch.
:mod:`.depth` and :mod:`.semantics` register a source under each of these names."""

from __future__ import annotations

from pathlib import Path

from ..constants import MONO_SHIPPED, SEG_MODEL, SEG_WEIGHTS_FILE
from .model_card import CARD_FILE

DEPTH_SOURCES = ("bm", "gt", "raft", "sgbm")  # the names that need no argument
PARAMETRIC_DEPTH_SOURCES = ("mono", "raft")  # written "kind:argument", the argument the model
MODEL_PREFIX = "model:"  # "model:DIR", the segmentation model in folder DIR
PACKAGED = Path(__file__).resolve().parent / "models"  # models shipped with warpsplat


def packaged_model(name: str) -> Path:
    """The folder of the shipped model ``name`` (``warpsplat/perception/models/<name>``)."""
    return PACKAGED / name


def shipped_model_available() -> bool:
    """Whether the package holds its default segmentation model's card and weights."""
    folder = packaged_model(SEG_MODEL)
    return (folder / CARD_FILE).is_file() and (folder / SEG_WEIGHTS_FILE).is_file()


def depth_source(text: str) -> str:
    """``text`` if it names a depth source (``gt``, ``sgbm``, ``bm``, ``raft``, ``raft:DIR``, ``mono:NAME``);
    an ``argparse`` type."""
    kind, sep, arg = str(text).partition(":")
    if (not sep and kind in DEPTH_SOURCES) or (sep and kind in PARAMETRIC_DEPTH_SOURCES and arg):
        return text
    raise ValueError(f"depth source must be one of {', '.join(depth_source_names())}, got {text!r}")


def depth_source_names() -> list[str]:
    """Every depth source a user can name: the plain ones, the shipped models (``mono:small``) and the
    model-folder forms (``raft:DIR``)."""
    return (sorted(DEPTH_SOURCES) + [f"mono:{name}" for name in sorted(MONO_SHIPPED)]
            + [f"{kind}:DIR" for kind in sorted(PARAMETRIC_DEPTH_SOURCES)])


def semantic_source_names() -> list[str]:
    """The semantic sources registered by name: ``gt``, and ``manet`` where the package holds it."""
    return sorted(["gt"] + ([SEG_MODEL] if shipped_model_available() else []))


def check_semantic_source(name) -> str:
    """``name`` if it is a registered source or ``"model:DIR"``; ValueError naming ``name`` otherwise."""
    if not isinstance(name, str) or not (name in semantic_source_names()
                                         or (name.startswith(MODEL_PREFIX) and len(name) > len(MODEL_PREFIX))):
        raise ValueError(f"semantic source must be one of {', '.join(semantic_source_names())} or {MODEL_PREFIX}DIR "
                         f"(a segmentation model directory), got {name!r}")
    return name
