"""``python -m server [flags]``: the same as ``ddc serve [flags]``."""

import argparse
import sys

from .cli import add_serve_args, run_serve

parser = argparse.ArgumentParser(prog="python -m server", description="Serve the ddc job API.")
add_serve_args(parser)
sys.exit(run_serve(parser.parse_args()))
