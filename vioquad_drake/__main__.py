import sys

from vioquad_drake.cli import main

sys.exit(main())
