import sys

from fascdf.cli import main

sys.exit(main())
