"""`python -m bikejax._cli`: the `bikejax` command."""

import sys

from . import main

sys.exit(main())
