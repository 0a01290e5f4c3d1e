"""``python -m wamhand_warp``: the same as the ``wamhand`` command."""

from wamhand_warp.cli import main

main()
