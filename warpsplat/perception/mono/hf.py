"""Importing ``transformers`` safely from a warpsplat checkout.

transformers imports the Hugging Face ``kernels`` package when it is installed; run from the repository
root, ``import kernels`` finds warpsplat's own top-level ``kernels/`` folder (installed as
``warpsplat.kernels``) instead and the import fails. :func:`transformers` imports what the depth
models need with the current directory left off ``sys.path`` for the duration."""

from __future__ import annotations

import importlib
import os
import sys

_MODULES = ("transformers", "transformers.integrations.hub_kernels", "transformers.models.auto.modeling_auto",
            "transformers.models.depth_anything.modeling_depth_anything", "transformers.models.dpt.modeling_dpt",
            "transformers.models.glpn.modeling_glpn")


def transformers():
    """The ``transformers`` module, with the depth-model modules imported."""
    if "transformers.integrations.hub_kernels" in sys.modules:
        return sys.modules["transformers"]  # imported (and quietened) before
    here = {"", ".", os.getcwd()}
    saved = list(sys.path)
    shadow = sys.modules.get("kernels")
    if shadow is not None and not hasattr(shadow, "__version__"):
        del sys.modules["kernels"]  # warpsplat's kernels folder imported as a top-level module
    try:
        sys.path[:] = [p for p in sys.path if p not in here and os.path.abspath(p or ".") != os.getcwd()]
        for name in _MODULES:
            importlib.import_module(name)
    finally:
        sys.path[:] = saved
        if shadow is not None and "kernels" not in sys.modules:
            sys.modules["kernels"] = shadow
    T = sys.modules["transformers"]
    T.utils.logging.disable_progress_bar()
    T.utils.logging.set_verbosity_error()
    return T
