import sys

from romo.cli import main

sys.exit(main())
