"""``python -m bench``: the renderer benchmark (bench/pixel.py), ``make bench``. The other
measurements run as ``python -m bench.<name>`` (bench/__init__.py lists them)."""

import sys

from bench.common import run_cli
from bench.pixel import make_parser, run_bench

sys.exit(run_cli(make_parser(), run_bench))
