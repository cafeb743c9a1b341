"""The one error type for bad input. Its message names the file, episode and key where known."""


class ForkError(ValueError):
    """Bad input to lerobot-fork (a file, an episode, a key, a config value)."""

    def __init__(self, message: str, *, file=None, episode=None, key=None):
        where = ", ".join(
            f"{name} {value}" for name, value in (("file", file), ("episode", episode), ("key", key)) if value is not None
        )
        super().__init__(f"{where}: {message}" if where else message)
        self.file, self.episode, self.key = file, episode, key
