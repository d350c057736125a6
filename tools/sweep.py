#!/usr/bin/env python3
"""Thin script of the `dct-sweep` entry point (dct_tools.cli.sweep_main):

    tools/sweep.py DESIGN --out DIR [--scheduler ADDRESS | --workers N | --serial] [--resume]
    tools/sweep.py plot DIR [--x F --y F] [--metrics j_peak,t_shift,E]
"""

import sys

from dct_tools.cli import sweep_main

if __name__ == "__main__":
    sys.exit(sweep_main())
