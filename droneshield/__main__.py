import sys

from droneshield.cli import main

sys.exit(main())
