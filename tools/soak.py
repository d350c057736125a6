#!/usr/bin/env python3
"""Thin script of the soak (dct_tools.soak.main): the reference drive repeated in closed loop,
both FMUs serialized and restored into fresh instances every PERIOD s, against the
uninterrupted run, with a progress bar and a summary table per level:

    tools/soak.py [--duration 7200] [--level 1] [--level 0] [--restore-every 60] [--json PREFIX]

Needs dist/*.fmu (./fmu-pack) and target/release/dct-run (cargo build --release -p dct-runner).
"""

import sys

from dct_tools.soak import main

if __name__ == "__main__":
    sys.exit(main())
