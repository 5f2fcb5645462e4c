"""``python -m copskin.cli ...``: the same command as ``copskin ...``."""

import sys

from copskin.cli import main

sys.exit(main())
