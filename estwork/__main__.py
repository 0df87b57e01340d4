"""``python -m estwork``."""

import sys

from estwork.cli import main

sys.exit(main())
