"""``python -m copskin`` (as ``copskin``; used by ``copskin sweep`` and ``torchrun -m copskin``)."""

import sys

from copskin.cli import main

sys.exit(main())
