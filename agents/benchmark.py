"""`flexsat benchmark` as a script: python agents/benchmark.py --help"""

import sys

from flexsat_gym.cli.benchmark import main

if __name__ == "__main__":
    sys.exit(main())
