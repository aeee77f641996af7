"""``python -m lwbc.cli``: the ``lwbc`` command."""

import sys

from lwbc.cli import main

sys.exit(main())
