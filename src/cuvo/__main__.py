"""`python -m cuvo ...` (used by torchrun: `torchrun --nproc_per_node N -m cuvo train ...`)."""

import sys

from cuvo.cli.main import main

sys.exit(main())
