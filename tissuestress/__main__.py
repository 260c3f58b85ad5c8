import sys

from tissuestress.cli import main

sys.exit(main())
