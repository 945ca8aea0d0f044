"""python evaluate.py --data DATA [--split test]: the paper's table on our data, the same as `curbnet evaluate`."""
import sys

from curbnet.cli import main

if __name__ == "__main__":
    sys.exit(main(["evaluate", *sys.argv[1:]]))
