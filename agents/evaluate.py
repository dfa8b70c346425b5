"""`flexsat evaluate` as a script: python agents/evaluate.py --help"""

import sys

from flexsat_gym.cli.evaluate import main

if __name__ == "__main__":
    sys.exit(main())
