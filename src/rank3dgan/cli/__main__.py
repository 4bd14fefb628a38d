"""``python -m rank3dgan.cli``."""

from rank3dgan.cli import main

raise SystemExit(main())
