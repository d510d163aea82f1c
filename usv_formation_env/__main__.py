"""``python -m usv_formation_env``: the command-line interface (see :mod:`usv_formation_env.cli`)."""

from .cli import main

raise SystemExit(main())
