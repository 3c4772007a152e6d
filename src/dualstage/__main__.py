"""``python -m dualstage`` is the ``dualstage`` command."""

import sys

from .cli import main

sys.exit(main())
