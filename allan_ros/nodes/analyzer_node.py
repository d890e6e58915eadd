"""`allan_analyzer`: not implemented yet (tracked in issue 6)."""

from __future__ import annotations

import argparse
import sys


def main(argv: list[str] | None = None) -> int:
    """Entry point; says plainly that the executable is not implemented yet."""
    parser = argparse.ArgumentParser(
        prog="allan_analyzer", description="not implemented yet (issue 6)"
    )
    parser.parse_known_args(argv)
    print("allan_analyzer: not implemented yet (issue 6)", file=sys.stderr)
    return 1


if __name__ == "__main__":
    sys.exit(main())
