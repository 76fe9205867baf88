"""Sphinx configuration of the sklearn-gmoe documentation.

Build (warnings are errors, as in CI; no network access is needed)::

    python -m sphinx -W --keep-going -b html docs docs/_build/html

Add ``-D plot_gallery=0`` to skip running the examples while editing the text.
"""

import os
import re
import subprocess
import sys
from pathlib import Path

# Examples train small networks. On a shared 2-core machine, torch's default of one OpenMP thread
# per core made training about 10 times slower (threads spin while waiting for a busy core), so
# the docs build runs torch on one thread. This must happen before torch is first imported.
os.environ.setdefault("OMP_NUM_THREADS", "1")

import matplotlib  # noqa: E402

matplotlib.use("Agg")

import sklearn_gmoe  # noqa: E402

project = "sklearn-gmoe"
author = "the sklearn-gmoe developers"
copyright = "2025, the sklearn-gmoe developers"
release = sklearn_gmoe.__version__
version = ".".join(release.split(".")[:2])

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
    "sphinx_gallery.gen_gallery",
]

templates_path = ["_templates"]
root_doc = "index"

exclude_patterns = ["_build", "Thumbs.db", ".DS_Store"]

# Unresolved cross-references (e.g. to torch or skorch classes, without intersphinx) are not
# errors: CI has no network to fetch other projects' inventories.
nitpicky = False

autosummary_generate = True
autodoc_member_order = "bysource"
autodoc_typehints = "none"

# The estimators are skorch NeuralNet subclasses: listing every member would pull in skorch's
# docstrings, which are not numpydoc. The templates in _templates/autosummary choose the members.
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False

html_theme = "alabaster"
html_theme_options = {
    "description": "Guided Mixture of Experts for scikit-learn",
    "fixed_sidebar": True,
}
html_static_path = []

sphinx_gallery_conf = {
    "examples_dirs": "../examples",
    "gallery_dirs": "auto_examples",
    "filename_pattern": "/plot_",
    "abort_on_example_error": True,
    "within_subsection_order": "sphinx_gallery.sorting.FileNameSortKey",
    "download_all_examples": False,
    "remove_config_comments": True,
    "show_memory": False,
}


def _skip_metadata_requests(app, what, name, obj, skip, options):
    """Leave out the ``set_<method>_request`` methods that scikit-learn generates on the classes.

    They are defined on each class (so ``:members:`` finds them), their docstrings link into the
    scikit-learn documentation, and the user guide explains metadata routing instead.
    """
    if re.fullmatch(r"set_\w+_request", name):
        return True
    return None


_CLI_COMMANDS = ("demo", "train", "evaluate", "predict", "replay")


def _write_cli_help(app):
    """Write ``gmoe --help`` and ``gmoe COMMAND --help`` for the CLI page to include."""
    folder = Path(app.srcdir) / "generated" / "cli"
    folder.mkdir(parents=True, exist_ok=True)
    run = "import sys; from sklearn_gmoe.cli import main; sys.exit(main())"
    env = {**os.environ, "COLUMNS": "88"}  # argparse wraps to the terminal width
    for name, args in [("gmoe", [])] + [(command, [command]) for command in _CLI_COMMANDS]:
        result = subprocess.run(
            [sys.executable, "-c", run, *args, "--help"],
            capture_output=True, text=True, env=env, check=True,
        )
        text = result.stdout.replace("usage: -c", "usage: gmoe")
        path = folder / f"{name}.txt"
        if not path.exists() or path.read_text() != text:
            path.write_text(text)


def setup(app):
    app.connect("builder-inited", _write_cli_help)
    app.connect("autodoc-skip-member", _skip_metadata_requests)
