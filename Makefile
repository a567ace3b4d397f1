# Two commands run everything on a fresh machine:  `make demo`  and  `make test`.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
# Warp's compiled kernels are cached here, so only the first run compiles them.
export WARP_CACHE_PATH ?= $(CURDIR)/.cache/warp
# torch 2.14.1 + torchvision 0.29.1 lie on the project's machines (segmentation-models-pytorch needs
# torchvision, and PyPI's torchvision does not import beside the 2.13.0 CPU file); elsewhere pip fetches them.
TORCH ?= torch==2.14.1 torchvision==0.29.1
# Without an NVIDIA GPU, the CPU build of those pins (no CUDA libraries: about 2 GB in .venv instead of 6.6 GB)
# from PyTorch's own index, where it answers; else (PyPI only) today's pins as above, CUDA build included.
TORCH_CPU_INDEX ?= https://download.pytorch.org/whl/cpu
HAS_NVIDIA_GPU := $(shell nvidia-smi -L >/dev/null 2>&1 && echo yes)

.PHONY: setup browser demo test bench clean

setup: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	@if [ -z "$(HAS_NVIDIA_GPU)" ] && $(BIN)/python -c "import urllib.request as u; u.urlopen('$(TORCH_CPU_INDEX)/torch/', timeout=10)" 2>/dev/null; then \
		echo "no NVIDIA GPU: installing the CPU build of $(TORCH) from $(TORCH_CPU_INDEX)"; \
		$(BIN)/python -m pip install -q --index-url $(TORCH_CPU_INDEX) $(TORCH); \
	else \
		[ -n "$(HAS_NVIDIA_GPU)" ] || echo "no NVIDIA GPU, but $(TORCH_CPU_INDEX) does not answer: installing $(TORCH) from the usual index (the CUDA build where that is all it has)"; \
		$(BIN)/python -m pip install -q $(TORCH); \
	fi
	@$(BIN)/python -c "import torch; print('installed torch', torch.__version__, '(CUDA build)' if torch.version.cuda else '(CPU build)')"
	$(BIN)/python -m pip install -q -e ".[dev]"
	touch $@

demo: setup
	$(BIN)/warpsplat demo --out runs/demo

# The viewer test drives Debian's headless Chromium; install it when missing and we may (root + apt-get:
# chromium and the packages it needs), apt's output in $(APT_LOG), one line here.
APT_LOG ?= .cache/apt-chromium.log
CHROMIUM ?= /usr/bin/chromium
browser:
	@if [ ! -x $(CHROMIUM) ] && [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
		mkdir -p "$$(dirname $(APT_LOG))"; \
		printf "installing Debian's chromium for the viewer test (apt-get, output in $(APT_LOG)) ... "; \
		if (apt-get update -q && apt-get install -y -q chromium) >$(APT_LOG) 2>&1; then echo "done"; \
		else echo "failed: the browser test will be skipped"; fi; \
	fi

test: setup browser
	$(BIN)/python -m pytest -q

# The documentation site (MkDocs + mkdocstrings, mkdocs.yml), built offline into site/; strict: a broken
# link or an API reference that does not resolve fails the build. Open site/index.html in a browser.
.PHONY: docs
docs: setup
	$(BIN)/mkdocs build --strict --site-dir site

bench: setup
	$(BIN)/python benchmarks/bench_rasterizer.py

clean:
	rm -rf $(VENV) .cache .pytest_cache build site *.egg-info
