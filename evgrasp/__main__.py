"""``python -m evgrasp``: the command line, as the ``evgrasp`` script."""

from evgrasp.cli import main

raise SystemExit(main())
