"""``python -m wamhand_warp.cli``: the same as the ``wamhand`` command."""

from wamhand_warp import phases

phases.install()  # SIGINT / SIGTERM handled from the first line, before the commands are imported

from wamhand_warp.cli import main  # noqa: E402

main()
