"""``python -m cropnav_gym.cli``: the ``cropnav`` command."""

import sys

from cropnav_gym.cli import main

sys.exit(main())
