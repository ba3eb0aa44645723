"""Sphinx configuration: the Markdown pages through MyST, the API reference from
the installed package's numpydoc docstrings."""
import fantrack

project = "fantrack"
author = "fantrack developers"
copyright = "fantrack developers"
release = version = fantrack.__version__

extensions = ["myst_parser", "sphinx.ext.autodoc", "sphinx.ext.autosummary", "numpydoc"]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build"]
myst_heading_anchors = 3
numpydoc_show_class_members = False
numpydoc_validation_checks = set()
autodoc_member_order = "bysource"
html_theme = "alabaster"
