"""``python -m sklearn_gmoe``: the ``gmoe`` command."""

from .cli import main

raise SystemExit(main())
