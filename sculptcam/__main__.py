"""`python -m sculptcam` is the `sculptcam` command."""

import sys

from sculptcam.cli import main

sys.exit(main())
