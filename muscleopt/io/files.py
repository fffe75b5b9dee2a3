"""Reading inputs and writing outputs safely.

Reading: regular files only (a FIFO or a device would block or never end),
of bounded size (``muscleopt.io.limits``).

Writing: every output of a run goes to a temporary file in its folder first;
only when all are complete are they put in place, all or none. Without
``force`` an output is placed with ``os.link`` (or ``renameat2`` with
RENAME_NOREPLACE where links are not supported), which fails if the name
exists: two runs racing for the same name cannot both win. With ``force``
only regular files are replaced (never a device, a FIFO, a folder, or what a
symlink to one of those points at); a symlink to a regular file is written
through. New files get the mode the umask allows, as any other tool's.
"""
from __future__ import annotations

import errno
import os
import stat
from pathlib import Path
from typing import BinaryIO, Callable, Iterable, Sequence, Union

from muscleopt.errors import UserError
from muscleopt.io.limits import MAX_MODEL_BYTES, check_size

# What an output holds: its bytes, or a function that writes them to a binary stream
# (for outputs too large to build in memory).
Content = Union[bytes, Callable[[BinaryIO], None]]

_KINDS = {stat.S_IFIFO: "a FIFO", stat.S_IFCHR: "a character device", stat.S_IFBLK: "a block device",
          stat.S_IFSOCK: "a socket", stat.S_IFDIR: "a folder", stat.S_IFLNK: "a symlink"}


def file_kind(mode: int) -> str:
    """What a file of this st_mode is, in words ("a FIFO", "a symlink", ...)."""
    return _KINDS.get(stat.S_IFMT(mode), "not a regular file")


_kind = file_kind


# -- reading ---------------------------------------------------------------------------

def open_regular(path, what: str = "model") -> BinaryIO:
    """Open ``path`` for reading if it is (a symlink to) a regular file. Opened
    without blocking, so a FIFO is refused instead of waiting for a writer."""
    path = Path(path)
    try:
        descriptor = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise UserError(f"{path}: no such file") from None
    except OSError as error:
        raise UserError(f"{path}: cannot read ({error.strerror})") from None
    mode = os.fstat(descriptor).st_mode
    if not stat.S_ISREG(mode):
        os.close(descriptor)
        if stat.S_ISDIR(mode):
            raise UserError(f"{path}: is a folder, not a {what} file")
        raise UserError(f"{path}: is {_kind(mode)}, not a {what} file; muscleopt reads "
                        "regular files only")
    os.set_blocking(descriptor, True)
    return os.fdopen(descriptor, "rb")


def read_regular(path, limit: int = MAX_MODEL_BYTES, what: str = "model") -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes."""
    with open_regular(path, what) as stream:
        check_size(str(path), os.fstat(stream.fileno()).st_size, limit, what)
        try:
            data = stream.read(limit + 1)  # a file that grows while read stays bounded
        except OSError as error:
            raise UserError(f"{path}: cannot read ({error.strerror})") from None
    check_size(str(path), len(data), limit, what)
    return data


# -- checking outputs before any work ---------------------------------------------------

def _resolved(path: Path) -> Path:
    return Path(os.path.realpath(path))


def _identities(path: Path, folders: dict) -> tuple:
    """What names one file: the path after symlinks and ``..``, and, if it
    exists, its (device, inode) (hard links). ``folders`` caches resolved
    folders: a cohort's outputs share one."""
    try:
        info = os.lstat(path)
    except (OSError, ValueError):
        info = None
    if (info is not None and stat.S_ISLNK(info.st_mode)) or path.name in ("", ".", ".."):
        resolved = _resolved(path)
    else:
        folder = str(path.parent)
        if folder not in folders:
            folders[folder] = _resolved(path.parent)
        resolved = folders[folder] / path.name
    if info is not None and stat.S_ISLNK(info.st_mode):
        try:
            info = os.stat(path)
        except OSError:
            info = None
    return (resolved,) if info is None else (resolved, (info.st_dev, info.st_ino))


def _destination(path: Path, force: bool) -> Path:
    """Where ``path`` is written (through a symlink to a regular file), after
    refusing what cannot or may not be replaced."""
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise UserError(f"{path}: the folder {folder} does not exist")
    try:
        link = os.lstat(path)
    except FileNotFoundError:
        return _resolved(folder) / path.name
    except OSError as error:
        raise UserError(f"{path}: cannot write ({error.strerror})") from None
    try:
        mode = os.stat(path).st_mode
    except OSError:
        raise UserError(f"{path}: is a symlink to nothing (remove it or give another name)") from None
    if stat.S_ISDIR(mode):
        raise UserError(f"{path}: is a folder, not a file to write")
    if not stat.S_ISREG(mode):
        through = " (through a symlink)" if stat.S_ISLNK(link.st_mode) else ""
        raise UserError(f"{path}: is {_kind(mode)}{through}; muscleopt replaces regular files only")
    if not force:
        raise UserError(f"{path}: exists (use --force to overwrite)")
    return _resolved(path)


def check_outputs(outputs: Sequence[tuple[str, object]], inputs: Iterable = (),
                  force: bool = False) -> None:
    """Refuse, before any work, outputs that cannot be written: an output
    equal to an input or to another output (after symlinks and ``..``, or a
    hard link), a missing folder, an existing file without ``force``,
    anything but a regular file with it. ``outputs`` are (option, path)
    pairs (None paths are skipped), named by option in messages. Linear in
    outputs and inputs (a cohort has 10,000 of each)."""
    given = [(option, Path(path)) for option, path in outputs if path is not None]
    sources: dict = {}
    folders: dict = {}
    for source in (Path(p) for p in inputs if p is not None):
        for identity in _identities(source, folders):
            sources.setdefault(identity, source)
    written: dict = {}
    for option, path in given:
        identities = _identities(path, folders)
        for identity in identities:
            if identity in sources:
                raise UserError(f"{path}: {option} would overwrite the input {sources[identity]}")
        for identity in identities:
            if identity in written:
                raise UserError(f"{path}: given as both {written[identity]} and {option}")
        for identity in identities:
            written.setdefault(identity, option)
        _destination(path, force)


# -- writing ---------------------------------------------------------------------------

def _umask() -> int:
    try:
        with open("/proc/self/status") as status:
            for line in status:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def new_file_mode() -> int:
    """The mode a new file gets from the umask (0o666 & ~umask)."""
    return 0o666 & ~_umask()


def _temporary(folder: Path, suffix: str) -> tuple[int, str]:
    """A new file in ``folder`` with a short name (within NAME_MAX whatever the
    output's name is)."""
    for _ in range(100):
        name = folder / f".muscleopt-{os.urandom(6).hex()}{suffix}"
        try:
            return os.open(name, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0),
                           0o600), str(name)
        except FileExistsError:
            continue
    raise FileExistsError(errno.EEXIST, "no free temporary name", str(folder))


_RENAME_NOREPLACE = 1
_AT_FDCWD = -100


def _rename_noreplace(source: str, destination: str) -> None:
    """renameat2(RENAME_NOREPLACE) where the C library has it."""
    import ctypes  # rarely needed: only on file systems without hard links

    libc = ctypes.CDLL(None, use_errno=True)
    function = getattr(libc, "renameat2", None)
    if function is None:
        raise OSError(errno.ENOSYS, "renameat2 is not available", destination)
    if function(_AT_FDCWD, os.fsencode(source), _AT_FDCWD, os.fsencode(destination),
                _RENAME_NOREPLACE) != 0:
        code = ctypes.get_errno()
        raise OSError(code, os.strerror(code), destination)


# What os.link raises where a file system has no hard links (FAT, exFAT, some shares).
_NO_HARD_LINKS = (errno.EPERM, errno.EOPNOTSUPP, errno.ENOTSUP, errno.EMLINK, errno.ENOSYS)


def _place_new(temporary: str, destination: Path) -> None:
    """Give the complete temporary file its final name, failing if the name exists."""
    try:
        os.link(temporary, destination)
    except FileExistsError:
        raise
    except OSError as error:
        if error.errno not in _NO_HARD_LINKS:
            raise
        try:
            _rename_noreplace(temporary, str(destination))  # file systems without hard links
        except OSError as fallback:
            if fallback.errno not in (errno.EINVAL, errno.ENOSYS):
                raise
            # Neither: check, then rename (not atomic against a concurrent run).
            if os.path.lexists(destination):
                raise FileExistsError(errno.EEXIST, "exists", str(destination)) from None
            os.rename(temporary, destination)


def _write_content(descriptor: int, content: Content, mode: int) -> None:
    with os.fdopen(descriptor, "wb") as stream:
        os.fchmod(stream.fileno(), mode)
        if callable(content):
            content(stream)
        else:
            stream.write(content)
        stream.flush()
        os.fsync(stream.fileno())


def write_all_atomically(outputs: Sequence[tuple[object, Content]], *, force: bool = True) -> None:
    """Write several files as one step: all of them, complete, or none, and
    without ``force`` never over an existing name (checked atomically when
    the name is taken). A failure leaves existing files untouched and no
    temporary file behind."""
    outputs = [(Path(path), content) for path, content in outputs]
    check_outputs([("output", path) for path, _ in outputs], force=force)
    destinations = [_destination(path, force) for path, _ in outputs]
    mode = new_file_mode()
    temporaries: list[str] = []
    try:
        for (path, content), destination in zip(outputs, destinations):
            try:
                descriptor, temporary = _temporary(destination.parent, ".tmp")
            except OSError as error:
                raise UserError(f"{path}: cannot write in {destination.parent} "
                                f"({error.strerror})") from None
            temporaries.append(temporary)
            try:
                _write_content(descriptor, content, mode)
            except OSError as error:
                raise UserError(f"{path}: cannot write ({error.strerror or error})") from None
        _place_all(outputs, destinations, temporaries, force)
    finally:
        for temporary in temporaries:
            try:
                os.unlink(temporary)
            except FileNotFoundError:
                pass


def write_atomically(path, data: Content, *, force: bool = True) -> None:
    """Write one file as ``write_all_atomically`` does."""
    write_all_atomically([(path, data)], force=force)


def _place_all(outputs, destinations, temporaries, force: bool) -> None:
    """Put the complete temporary files in place; if one fails, undo the ones
    before it (a replaced file is kept, as a hard link or moved aside, until all
    succeeded)."""
    placed: list[tuple[Path, str | None]] = []  # (destination, backup of what it replaced)
    path = None
    try:
        for (path, _), destination, temporary in zip(outputs, destinations, temporaries):
            if force and os.path.lexists(destination):
                _destination(destination, force)  # still a regular file?
                descriptor, backup = _temporary(destination.parent, ".old")
                os.close(descriptor)
                os.unlink(backup)
                try:
                    os.link(destination, backup)
                except OSError as error:
                    if error.errno not in _NO_HARD_LINKS:
                        raise
                    os.rename(destination, backup)  # no hard links: move it aside instead
                placed.append((destination, backup))
                os.replace(temporary, destination)
            else:
                _place_new(temporary, destination)
                placed.append((destination, None))
    except FileExistsError:
        _undo(placed)
        raise UserError(f"{path}: exists (use --force to overwrite)") from None
    except OSError as error:
        _undo(placed)
        raise UserError(f"{path}: cannot write ({error.strerror or error})") from None
    except BaseException:
        _undo(placed)
        raise
    for _, backup in placed:
        if backup is not None:
            os.unlink(backup)


def _undo(placed) -> None:
    for destination, backup in reversed(placed):
        try:
            if backup is not None:
                os.replace(backup, destination)
            else:
                os.unlink(destination)
        except OSError:
            pass


def unique_stems(stems, reserved=()) -> list[str]:
    """File stems made unique in order, avoiding ``reserved``: a, a, b -> a,
    a-2, b. Case is ignored (A, a -> A, a-2): on macOS and Windows the two
    would name the same file."""
    taken = {name.casefold() for name in reserved}
    unique = []
    for stem in stems:
        candidate, count = stem, 1
        while candidate.casefold() in taken:
            count += 1
            candidate = f"{stem}-{count}"
        taken.add(candidate.casefold())
        unique.append(candidate)
    return unique


def write_all_making_folders(outputs: Sequence[tuple[object, Content]], folders, *,
                             force: bool = True) -> None:
    """``write_all_atomically(outputs)`` after making each of ``folders``
    (in order, None skipped) that is missing; those this call made are
    removed again when the write fails, so a failed run leaves no folder."""
    made = []
    try:
        for folder in dict.fromkeys(f for f in folders if f is not None):
            try:
                Path(folder).mkdir()
                made.append(Path(folder))
            except FileExistsError:
                pass  # write_all_atomically refuses it if it is no folder
        write_all_atomically(outputs, force=force)
    except BaseException:
        for folder in reversed(made):
            try:
                folder.rmdir()  # empty: write_all_atomically leaves nothing on failure
            except OSError:
                pass
        raise
