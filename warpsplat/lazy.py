"""Packages whose exported names import their submodule on first use (PEP 562), so that importing a
package, or the command line that lies in ``warpsplat``, loads no torch, Warp or OpenCV until a
command needs them."""

from __future__ import annotations

import importlib
import importlib.util
import sys
import types


class LazyPackage(types.ModuleType):
    """A package whose ``_lazy_exports`` (``{name: submodule}``, the submodule relative, as
    ``".camera"``) load on first use; any other submodule is an attribute on first use too."""

    _lazy_exports: dict = {}

    def __getattr__(self, name: str):  # only for names not set yet
        where = self._lazy_exports.get(name)
        if where is not None:
            source = importlib.import_module(where, self.__name__)
            for other, place in self._lazy_exports.items():  # every name from that submodule at once
                if place == where:
                    self.__dict__[other] = getattr(source, other)
            return self.__dict__[name]
        if not name.startswith("__"):
            try:
                return importlib.import_module(f"{self.__name__}.{name}")
            except ModuleNotFoundError as exc:
                if exc.name != f"{self.__name__}.{name}":
                    raise
        raise AttributeError(f"module {self.__name__!r} has no attribute {name!r}")

    def __setattr__(self, name: str, value) -> None:
        """An exported name keeps its value when a submodule of the same name is imported (as
        ``warpsplat.render``, the function, beside the module ``warpsplat.render``)."""
        where = self._lazy_exports.get(name)
        if where is not None and isinstance(value, types.ModuleType):
            if value.__name__ == importlib.util.resolve_name(where, self.__name__):
                value = getattr(value, name)
        super().__setattr__(name, value)

    def __dir__(self):
        return sorted(set(super().__dir__()) | set(self._lazy_exports))


def lazy_exports(package: str, exports: dict) -> None:
    """Make the names ``exports`` lists (``{submodule: "name name ..."}``, the submodule relative, as
    ``".camera"``) attributes of ``package`` (its ``__init__``'s ``__name__``) that import their
    submodule on first use."""
    names = {name: where for where, listed in exports.items() for name in listed.split()}
    module = sys.modules[package]
    module.__class__ = LazyPackage
    module.__dict__["_lazy_exports"] = names
    module.__dict__["__all__"] = sorted(names)
