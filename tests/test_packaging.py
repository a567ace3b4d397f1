"""The package installs non-editable too, with kernels/ inside it as warpsplat.kernels, and the
install leaves nothing behind in the checkout (it builds from a copy in a temporary folder), and
setuptools leaves no folder of the package out (its "Package would be ignored" warning)."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SOURCES = ("pyproject.toml", "README.md", "warpsplat", "kernels")  # what setuptools needs to build


def test_non_editable_install_imports_the_kernels_inside_the_package(tmp_path):
    before = sorted(p.name for p in ROOT.iterdir())
    source = tmp_path / "source"
    source.mkdir()
    for name in SOURCES:
        if (ROOT / name).is_dir():
            shutil.copytree(ROOT / name, source / name, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            shutil.copy2(ROOT / name, source / name)
    target = tmp_path / "site"
    built = subprocess.run([sys.executable, "-m", "pip", "install", "-v", "--no-deps", "--no-build-isolation",
                            "--target", str(target), str(source)], check=True, capture_output=True, text=True,
                           timeout=600)  # -v: the build's own warnings
    output = (built.stdout + built.stderr).splitlines()
    ignored = [line.strip() for line in output if "absent from the `packages`" in line]
    assert ignored == [], f"folders setuptools would not package (list them in pyproject.toml): {ignored}"
    assert (target / "warpsplat" / "kernels" / "projection.py").is_file()
    assert not (target / "kernels").exists(), "a top-level 'kernels' package must not be installed"
    subpackages = [p.parent.name for p in (ROOT / "warpsplat").glob("*/__init__.py")]
    missing = [name for name in subpackages if not (target / "warpsplat" / name / "__init__.py").is_file()]
    assert not missing, f"subpackages not installed (list them in pyproject.toml): {missing}"
    # every shipped model (segmentation and depth: weights + card) is installed as package data
    shipped = [p.relative_to(ROOT) for ext in ("json", "pt", "safetensors")
               for p in (ROOT / "warpsplat").glob(f"**/models/*/*.{ext}")]
    assert shipped, "no shipped model found in the checkout"
    assert [str(p) for p in shipped if not (target / p).is_file()] == []
    code = ("import warpsplat, warpsplat.kernels.projection as k; "
            "print(warpsplat.__file__); print(k.__file__)")
    env = {**os.environ, "PYTHONPATH": str(target)}
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, check=True, capture_output=True,
                         text=True, timeout=300).stdout.split()
    assert all(path.startswith(str(target)) for path in out), out
    assert sorted(p.name for p in ROOT.iterdir()) == before, "the install left files in the checkout"
