"""CLI subcommands, one module each (see `lerobot_fork.cli`)."""
