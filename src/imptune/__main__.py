"""``python -m imptune`` is the ``imptune`` command."""

import sys

from imptune.cli import main

sys.exit(main())
