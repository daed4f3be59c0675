"""``python -m ctc`` is the ``ctc`` command."""

import sys

from ctc.cli.main import main

sys.exit(main())
