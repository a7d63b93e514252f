import sys

from fascdf.tools.rig_emulator.cli import main

sys.exit(main())
