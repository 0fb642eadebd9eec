"""``python -m tpqp``: the command line."""

from tpqp.cli import main

raise SystemExit(main())
