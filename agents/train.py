"""`flexsat train` as a script: python agents/train.py --help"""

import sys

from flexsat_gym.cli.agents import run_main

if __name__ == "__main__":
    sys.exit(run_main("train"))
