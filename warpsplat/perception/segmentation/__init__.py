"""Semantic segmentation: the seed paper's model zoo (smp), its training recipe, model directories,
the semantic sources that use them, and the Table 4 benchmark.

- :mod:`.zoo`: the twelve architectures by name (normalisation and stride padding inside);
- :mod:`.losses`, :mod:`.schedule`, :mod:`.augment`: the recipe's loss, learning rate and augmentations;
- :mod:`.data`, :mod:`.train`, :mod:`.scoring`, :mod:`.curves`: training on a spirals set, resumable;
- :mod:`.model`: :class:`SegmentationModel` and its directory (weights + JSON card);
- :mod:`.source`: the ``"model:DIR"`` and ``"manet"`` semantic sources;
- :mod:`.bench`, :mod:`.zoo_run`: the Table 4 analogue and the all-architectures training run;
- :mod:`.cli`: ``warpsplat train-seg``, ``train-seg-zoo`` and ``bench-seg``.
"""

from ...lazy import lazy_exports

lazy_exports(__name__, {  # submodule: the names it gives, imported on first use
    ".model": "SegmentationModel",
    ".zoo": "ARCHITECTURES build_network default_encoder",
})
