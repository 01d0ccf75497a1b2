import sys

from hamrgen.cli import main

sys.exit(main())
