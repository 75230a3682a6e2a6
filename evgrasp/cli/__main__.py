"""``python -m evgrasp.cli``."""

from evgrasp.cli import main

raise SystemExit(main())
