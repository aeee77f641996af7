"""``python -m lwbc``: the ``lwbc`` command (what ``torchrun … -m lwbc train teacher …`` starts on each rank)."""

import sys

from lwbc.cli import main

sys.exit(main())
