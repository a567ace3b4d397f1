"""Progress bars and phase lines of the long jobs, each named by the task it belongs to where one is set
(:func:`labelled`: a demo's cell), so that the bars of two worker processes say which is which."""

from __future__ import annotations

import contextlib
import sys
from typing import Iterator

_LABELS: list[str] = []


@contextlib.contextmanager
def labelled(label: str) -> Iterator[None]:
    """Prefix every bar and phase line started meanwhile with ``label`` (``"cell: mapping"``)."""
    _LABELS.append(str(label))
    try:
        yield
    finally:
        _LABELS.pop()


def named(desc: str) -> str:
    """``desc`` prefixed with the current label, if any."""
    return f"{_LABELS[-1]}: {desc}" if _LABELS else desc


def bar(iterable=None, desc: str = "", **kwargs):
    """A tqdm bar (``tqdm.auto``) described as ``named(desc)``."""
    from tqdm.auto import tqdm

    return tqdm(iterable, desc=named(desc), **kwargs)


def phase(text: str, enabled: bool = True) -> None:
    """One line on stderr for a phase of a job that has no bar of its own (``enabled``: the job's progress)."""
    if enabled:
        print(named(text), file=sys.stderr, flush=True)


def count(n) -> str:
    """A count as a bar's postfix shows it: ``100,000``, not tqdm's ``1e+5``."""
    return f"{int(n):,}"
