"""``python -m fsp_ros <command>``: see :mod:`fsp_ros.tools.cli`."""

import sys

from fsp_ros.tools.cli import main

sys.exit(main())
