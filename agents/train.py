"""`flexsat train` as a script: python agents/train.py --help"""

import sys

from flexsat_gym.cli.train import main

if __name__ == "__main__":
    sys.exit(main())
