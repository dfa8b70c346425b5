"""`flexsat evaluate` as a script: python agents/evaluate.py --help"""

import sys

from flexsat_gym.cli.agents import run_main

if __name__ == "__main__":
    sys.exit(run_main("evaluate"))
