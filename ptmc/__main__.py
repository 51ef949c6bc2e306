"""``python -m ptmc`` is the ``ptmc`` command."""

import sys

from .cli import main

sys.exit(main())
