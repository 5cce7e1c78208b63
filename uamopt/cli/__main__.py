"""``python -m uamopt.cli ...``: the same as the ``uamopt`` command."""

from uamopt.cli.app import main

main()
