import sys

from bcrl.cli import main

sys.exit(main())
