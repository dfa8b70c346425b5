"""`flexsat benchmark` as a script: python agents/benchmark.py --help"""

import sys

from flexsat_gym.cli.agents import run_main

if __name__ == "__main__":
    sys.exit(run_main("benchmark"))
