import sys

from vfm_analysis.cli import main

sys.exit(main())
