"""``python -m ddc_cli ARGS``: the same as ``ddc ARGS``."""

import sys

from . import main

sys.exit(main())
