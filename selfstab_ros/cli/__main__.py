"""``python -m selfstab_ros.cli``: the ``selfstab`` command."""
import sys

from selfstab_ros.cli import main

sys.exit(main())
