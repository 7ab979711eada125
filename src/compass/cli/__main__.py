"""``python -m compass.cli`` (e.g. under ``torchrun``) runs the ``compass`` command."""

from compass.cli import main

raise SystemExit(main())
