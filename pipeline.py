#!/usr/bin/env python3
"""aliv3-ident entry point: ``python pipeline.py --help``."""

from aliv3_ident.pipeline.cli import console

if __name__ == "__main__":
    console()
