"""The one error type for bad input. Its message names the file, episode and key where known."""


class ForkError(ValueError):
    """Bad input to lerobot-fork (a file, an episode, a key, a config value)."""

    def __init__(self, message: str, *, file=None, episode=None, key=None):
        where = ", ".join(
            f"{name} {value}" for name, value in (("file", file), ("episode", episode), ("key", key)) if value is not None
        )
        super().__init__(f"{where}: {message}" if where else message)
        self.file, self.episode, self.key = file, episode, key


_OS_HINTS = {  # errno name -> what to do
    "ENOSPC": "the disk is full: free space there or choose another output folder",
    "EDQUOT": "the disk quota is used up: free space there or choose another output folder",
    "EFBIG": "the file grew beyond the size this process may write (ulimit -f): raise the limit or write elsewhere",
    "EROFS": "the file system is read-only: choose an output folder on a writable one",
    "EACCES": "no permission to write there: fix the folder's permissions or choose another output folder",
    "EPERM": "the folder does not allow this (immutable? `lsattr` shows it): choose another output folder",
    "EEXIST": "a file is in the way: the output must be a folder; move the file or choose another path",
    "ENOTDIR": "a file is in the way where a folder is needed: move it or choose another path",
    "EISDIR": "a folder is in the way where a file is needed: move it or choose another path",
    "EIO": "the device reported an I/O error: check the disk",
}


def os_error_message(err: OSError, path=None, *, name_path: bool = False) -> str:
    """One line for an I/O failure: the path (err.filename, else `path`; `path` first with name_path), what the
    system said, and what to do.

    >>> import errno
    >>> os_error_message(OSError(errno.ENOSPC, "No space left on device", "/data/out"))
    'file /data/out: No space left on device: the disk is full: free space there or choose another output folder'
    """
    import errno as errno_names

    name = errno_names.errorcode.get(err.errno or -1)
    if name is None:  # h5py and pyarrow put the errno into the text ("errno = 28", "[Errno 28]")
        for code, code_name in errno_names.errorcode.items():
            if f"errno = {code}," in str(err) or f"[Errno {code}]" in str(err):
                name = code_name
                break
    where = path if name_path and path is not None else err.filename or path
    what = (err.strerror or str(err) or type(err).__name__).strip().replace("\n", " ")
    hint = _OS_HINTS.get(name, "")
    if where is not None and err.filename2 and not name_path:
        where = f"{where} -> {err.filename2}"
    text = f"file {where}: {what}" if where is not None else what
    return f"{text}: {hint}" if hint and hint not in text else text


def io_error(err: OSError, path=None, *, name_path: bool = False) -> ForkError:
    """The ForkError for an I/O failure (os_error_message), naming err.filename or else `path`."""
    error = ForkError(os_error_message(err, path, name_path=name_path))
    error.file = path if name_path and path is not None else err.filename or path
    return error
