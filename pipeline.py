#!/usr/bin/env python3
"""aliv3-ident entry point: ``python pipeline.py --help``."""

import sys

from aliv3_ident.pipeline.cli import main

if __name__ == "__main__":
    sys.exit(main())
