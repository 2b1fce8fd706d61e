"""``python -m rpdhmm``: the command line (:mod:`rpdhmm.cli`)."""

from .cli import main

raise SystemExit(main())
