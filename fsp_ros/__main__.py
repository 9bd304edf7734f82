"""``python -m fsp_ros <command>``: see :mod:`fsp_ros.cli`."""

import sys

from fsp_ros.cli import main

sys.exit(main())
