"""``python -m uamopt``: the same command as ``uamopt``."""

from uamopt.cli import main

if __name__ == "__main__":
    main()
