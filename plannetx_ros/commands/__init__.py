"""Subcommands of ``plannetx-ros`` (see ``plannetx_ros.cli.COMMANDS``)."""
