"""``python -m illuminv_torch`` runs the ``illuminv`` command line."""

import sys

from .cli import main

sys.exit(main())
