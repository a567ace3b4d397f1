# The documentation site: `make docs` builds it offline into site/ (open site/index.html);
# tests/test_docs_site.py builds it in strict mode. Pages: docs/; API reference: docstrings (mkdocstrings);
# the command-line reference: each command's --help, rendered at build time (tools/docs_hooks.py).
site_name: warpsplat
site_description: Real-time semantic 3D Gaussian Splatting mapping for planetary rovers, on NVIDIA Warp kernels
docs_dir: docs
site_dir: site
use_directory_urls: false  # pages as page.html: the site works opened from the disk (file://)
strict: true
theme:
  name: material
  font: false  # no web fonts: the build and the site stay offline
  features: [navigation.sections, navigation.top, content.code.copy]
  palette: {scheme: default, primary: blue grey, accent: deep orange}
hooks:
  - tools/docs_hooks.py
markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc: {permalink: true}
  - pymdownx.superfences
  - pymdownx.highlight
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: null  # prose docstrings (no Google/NumPy sections)
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_signature_annotations: true
            separate_signature: false
            members_order: source
            heading_level: 3
            filters: ["!^_"]
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Getting started: quickstart.md
  - User guide:
      - Mapping and its settings: mapping.md
      - Perception models: perception.md
      - Map products and the viewer: products.md
      - Importing recordings: import.md
      - Data set layout: dataset.md
      - GPU use: gpu.md
  - Results:
      - Results and their history: results.md
      - "Report: the whole paper traverse (GPU)": paper_scale.md
      - "Report: the paper slice": paper_slice.md
  - Reference:
      - Command line: reference/cli.md
      - Python API: reference/api.md
      - Mapping API: reference/mapping.md
      - Data, perception, evaluation: reference/pipeline.md
      - Code layout and conventions: development.md
