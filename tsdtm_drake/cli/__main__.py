"""`python -m tsdtm_drake.cli`: the `tsdtm` command."""

import sys

from tsdtm_drake.cli import main

if __name__ == "__main__":
    sys.exit(main())
