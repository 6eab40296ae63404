import sys

from oymb.cli import main

sys.exit(main())
