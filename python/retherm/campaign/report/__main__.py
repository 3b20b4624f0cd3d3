"""``python -m retherm.campaign.report DIR [--models FILE]``."""

import sys

from retherm.campaign.report.cli import main

sys.exit(main())
