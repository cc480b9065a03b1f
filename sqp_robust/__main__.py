"""``python -m sqp_robust`` — the same as the ``sqp-robust`` command."""

import sys

from sqp_robust.cli.main import main

sys.exit(main())
