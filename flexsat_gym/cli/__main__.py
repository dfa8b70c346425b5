"""``python -m flexsat_gym.cli``: the ``flexsat`` command."""

import sys

from flexsat_gym.cli import main

sys.exit(main())
