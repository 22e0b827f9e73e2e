"""Sphinx configuration of the derod documentation.

Build: ``pip install -e '.[docs]' && sphinx-build -W -b html docs docs/_build/html``.
Pages are Markdown (MyST); the scene, CLI and API references and the gallery sources are
generated from the code by ``docs/_ext/derod_docs.py`` on every build; the gallery runs the
examples at their reduced sizes (``DEROD_EXAMPLES_SMALL=1``).

Why Sphinx (with MyST and sphinx-gallery) rather than MkDocs: autodoc reads derod's reST
docstrings as they are written, a few lines of Python generate the scene and CLI references
from the schema and the parsers, sphinx-gallery runs the examples' ``# %%`` cells and embeds
their printed output and figures, and ``-W`` makes every broken cross-reference an error.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
sys.path.insert(0, str(DOCS / "_ext"))

# the examples at their small sizes, writing under the build folder (not into results/)
os.environ.setdefault("DEROD_EXAMPLES_SMALL", "1")
os.environ.setdefault("DEROD_EXAMPLES_OUT", str(DOCS / "_build" / "examples_out"))
os.environ.setdefault("MPLBACKEND", "Agg")

import derod_docs  # noqa: E402

import derod  # noqa: E402

project = "derod"
author = "the derod authors"
copyright = "the derod authors (MIT license)"
release = derod.__version__
version = release

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.mathjax",
    "sphinx_gallery.gen_gallery",
    "derod_docs",
]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
# paper_values.md, the benchmark and module lists and validation.md (written by the
# classical-checks script, when present) are included into other pages
exclude_patterns = ["_build", "_generated/gallery_src", "_generated/benchmarks_list.md",
                    "_generated/module_list.md",
                    "paper_values.md", "validation.md", "Thumbs.db", ".DS_Store",
                    "**.ipynb_checkpoints"]
myst_enable_extensions = ["dollarmath", "deflist"]
myst_heading_anchors = 3
suppress_warnings = ["myst.header"]  # physics.md numbers its sections in the titles

autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_default_options = {"members": True, "undoc-members": False}

html_theme = "alabaster"
html_static_path: list[str] = []
html_title = f"derod {release}"
html_theme_options = {"description": "Discrete elastic rods and Lancret helices",
                      "fixed_sidebar": True}

sphinx_gallery_conf = {
    "examples_dirs": str(derod_docs.GALLERY_SRC),
    "gallery_dirs": "auto_examples",
    "filename_pattern": r"/[0-9][0-9]_",
    "ignore_pattern": r"_common\.py",
    "within_subsection_order": "FileNameSortKey",
    "image_scrapers": (derod_docs.png_scraper,),
    "download_all_examples": False,
    "remove_config_comments": True,
    "abort_on_example_error": True,
    "min_reported_time": 10**9,  # no wall times on the pages
    "show_memory": False,
    "write_computation_times": False,
    "plot_gallery": "True",
}
