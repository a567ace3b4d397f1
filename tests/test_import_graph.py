"""The package has no import circles: no module imports (at any depth, lazily inside a function too)
a module that imports it back. A circle is untied by moving the shared part down a level.

The graph is read from the source (``ast``), not by importing. A module's import of one of its own
parent packages is not an edge: Python imports the parents first anyway."""

import ast
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = {"warpsplat": ROOT / "warpsplat", "warpsplat.kernels": ROOT / "kernels"}  # name -> folder


def package_modules(packages: dict) -> dict:
    """``{dotted module name: file}`` of every ``.py`` under the packages' folders."""
    mods = {}
    for name, folder in packages.items():
        for f in sorted(Path(folder).rglob("*.py")):
            parts = list(f.relative_to(folder).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            mods[".".join([name] + parts)] = f
    return mods


def _absolute(module: str, level: int, package: list) -> str:
    """The dotted name of ``from <level dots><module> import ...`` in ``package`` (its name's parts)."""
    if not level:
        return module
    return ".".join(package[:len(package) - level + 1] + ([module] if module else []))


def _is_lazy_exports(node) -> bool:
    """Whether ``node`` is a call ``lazy_exports(__name__, {submodule: names})`` (warpsplat.lazy)."""
    return (isinstance(node, ast.Call) and getattr(node.func, "id", None) == "lazy_exports"
            and len(node.args) == 2 and isinstance(node.args[1], ast.Dict))


def imported_modules(mod: str, file: Path, mods: dict) -> set:
    """The package modules that ``mod`` imports anywhere in its source, its parent packages left out."""
    package = mod.split(".") if file.name == "__init__.py" else mod.split(".")[:-1]
    found = set()
    for node in ast.walk(ast.parse(file.read_text(), str(file))):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = _absolute(node.module or "", node.level, package)
            names = [f"{base}.{a.name}" if f"{base}.{a.name}" in mods else base for a in node.names]
        elif _is_lazy_exports(node):  # lazy_exports(__name__, {".camera": "Camera", ...}): imports on first use
            relative = [k.value for k in node.args[1].keys]
            names = [_absolute(r.lstrip("."), len(r) - len(r.lstrip(".")), package) for r in relative]
        else:
            continue
        found.update(n for n in names if n in mods)
    parents = {".".join(mod.split(".")[:k]) for k in range(1, mod.count(".") + 1)}
    return found - parents - {mod}


def import_circles(packages: dict) -> list:
    """The import circles of the packages: the strongly connected components (more than one module)
    of the import graph, each a sorted list of module names."""
    mods = package_modules(packages)
    graph = {m: imported_modules(m, f, mods) for m, f in mods.items()}
    index, low, on_stack, stack, circles = {}, {}, set(), [], []

    def visit(v):  # Tarjan's algorithm
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while not component or component[-1] != v:
                component.append(stack.pop())
                on_stack.discard(component[-1])
            if len(component) > 1:
                circles.append(sorted(component))

    for v in graph:
        if v not in index:
            visit(v)
    return circles


def test_the_package_has_no_import_circles():
    circles = import_circles(PACKAGES)
    assert circles == [], "import circles (untie them: move the shared part down a level): " + "; ".join(
        " <-> ".join(c) for c in circles)


def _write_package(root: Path, files: dict) -> Path:
    for name, text in files.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_text(textwrap.dedent(text))
    return root


def test_the_checker_finds_a_lazy_circle_and_an_absolute_one_but_not_parent_imports(tmp_path):
    pkg = _write_package(tmp_path / "pkg", {
        "__init__.py": "from .a import f\n",
        "a.py": "from .sub.b import g\ndef f():\n    return g()\n",
        "sub/__init__.py": "",
        "sub/b.py": "from .. import f  # its parent package: no edge\n"
                    "def g():\n    from ..a import f  # lazy: still a circle\n    return 1\n",
        "c.py": "import pkg.d\n",
        "d.py": "from pkg import c\n",
        "e.py": "from . import a\nfrom .sub import b\n",  # imports others, nothing imports it back
    })
    circles = import_circles({"pkg": pkg})
    assert sorted(circles) == [["pkg.a", "pkg.sub.b"], ["pkg.c", "pkg.d"]]


def test_the_checker_follows_lazy_exports(tmp_path):
    pkg = _write_package(tmp_path / "pkg", {
        "__init__.py": "",
        "lazy.py": "",
        "m/__init__.py": "from ..lazy import lazy_exports\nlazy_exports(__name__, {'.n': 'N', '..o': 'O'})\n",
        "m/n.py": "N = 1\n",
        "o.py": "import pkg.m\n",  # imports m, whose exports import o back (on first use)
    })
    mods = package_modules({"pkg": pkg})
    assert imported_modules("pkg.m", mods["pkg.m"], mods) == {"pkg.m.n", "pkg.o", "pkg.lazy"}
    assert import_circles({"pkg": pkg}) == [["pkg.m", "pkg.o"]]
