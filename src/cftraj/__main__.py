"""``python -m cftraj``: the same as the ``cftraj`` command."""

import sys

from cftraj.cli import main

sys.exit(main())
