"""``python -m tpk_opt``: the ``tpk-opt`` command."""
import sys

from tpk_opt.cli import main

sys.exit(main())
