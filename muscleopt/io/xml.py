"""Safe XML parsing and atomic file writing.

XML is parsed without entity expansion, DTD loading or network access: a
model file is data, never a program.
"""
from __future__ import annotations

import os
import re
import tempfile
from pathlib import Path

from lxml import etree

from muscleopt.errors import ModelError, UserError

_MAX_BYTES = 512 * 1024 * 1024


def parse_xml(path: str | os.PathLike) -> etree._ElementTree:
    path = Path(path)
    if not path.exists():
        raise UserError(f"{path}: no such file")
    if path.is_dir():
        raise UserError(f"{path}: is a folder, not a model file")
    try:
        data = path.read_bytes()
    except OSError as error:
        raise UserError(f"{path}: cannot read ({error.strerror})") from None
    return parse_xml_bytes(data, str(path))


def parse_xml_bytes(data: bytes, name: str) -> etree._ElementTree:
    if len(data) > _MAX_BYTES:
        raise ModelError("file too large for a model", name)
    parser = etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False,
                             dtd_validation=False, huge_tree=False, remove_comments=False)
    try:
        tree = etree.ElementTree(etree.fromstring(data, parser))
    except etree.XMLSyntaxError as error:
        # A DTD makes the parser fail on the entities it does not expand: say why.
        declaration = _dtd_declaration(data)
        if declaration is not None:
            raise _dtd_error(name, data, declaration.start()) from None
        line = error.lineno if error.lineno else None
        message = error.msg if hasattr(error, "msg") and error.msg else str(error)
        message = " ".join(message.split())
        raise ModelError(f"not well-formed XML ({message})", name, line) from None
    except ValueError as error:
        raise ModelError(f"not XML ({' '.join(str(error).split())})", name) from None
    docinfo = tree.docinfo
    if docinfo.internalDTD is not None or docinfo.externalDTD is not None or _has_entities(tree):
        declaration = _dtd_declaration(data)
        raise _dtd_error(name, data, declaration.start() if declaration else 0)
    return tree


_DTD = re.compile(rb"<!\s*(DOCTYPE|ENTITY)\b")
_FIRST_ELEMENT = re.compile(rb"<[A-Za-z_:]")


def _dtd_declaration(data: bytes):
    """Where a DTD starts in the prolog (before the first element), or None."""
    first = _FIRST_ELEMENT.search(data)
    return _DTD.search(data, 0, first.start() if first else len(data))


def _dtd_error(name: str, data: bytes, offset: int) -> ModelError:
    return ModelError("refusing an XML file with a DTD or entity declarations (<!DOCTYPE>, "
                      "<!ENTITY>): a model file needs neither, and entities are never expanded",
                      name, data.count(b"\n", 0, offset) + 1)


def _has_entities(tree) -> bool:
    return any(isinstance(node, etree._Entity) for node in tree.iter())


def write_atomically(path: str | os.PathLike, data: bytes, *, force: bool = True) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder
    and a rename, so that a failure never leaves a partial file and an
    existing file is replaced only by a complete one."""
    write_all_atomically([(path, data)], force=force)


def _check_writable(path: Path, force: bool) -> Path:
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise UserError(f"{path}: the folder {folder} does not exist")
    if path.is_dir():
        raise UserError(f"{path}: is a folder, not a file to write")
    if path.exists() and not force:
        raise UserError(f"{path}: exists (use --force to overwrite)")
    return folder


def write_all_atomically(outputs, *, force: bool = True) -> None:
    """Write several files as one step: every file goes to a temporary file
    first; only when all are complete are they renamed into place. A failure
    before that leaves no output at all and existing files untouched."""
    outputs = [(Path(path), data) for path, data in outputs]
    folders = [_check_writable(path, force) for path, _ in outputs]
    temporaries: list[str] = []
    try:
        for (path, data), folder in zip(outputs, folders):
            try:
                handle, temporary = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp",
                                                     dir=folder)
            except OSError as error:
                raise UserError(f"{path}: cannot write in {folder} ({error.strerror})") from None
            temporaries.append(temporary)
            try:
                with os.fdopen(handle, "wb") as stream:
                    stream.write(data)
                    stream.flush()
                    os.fsync(stream.fileno())
            except OSError as error:
                raise UserError(f"{path}: cannot write ({error.strerror or error})") from None
        _rename_all(outputs, temporaries, folders)
    finally:
        for temporary in temporaries:
            try:
                os.unlink(temporary)
            except FileNotFoundError:
                pass


def _rename_all(outputs, temporaries, folders) -> None:
    """Rename the complete temporary files into place; if one rename fails,
    undo the ones before it (an existing file is kept as a hard link until
    all renames have succeeded)."""
    backups: dict[Path, str | None] = {}
    path = None
    try:
        for (path, _), temporary, folder in zip(outputs, temporaries, folders):
            backup = None
            if path.exists():
                backup = tempfile.mktemp(prefix=f".{path.name}.", suffix=".old", dir=folder)
                os.link(path, backup)
            backups[path] = backup
            os.replace(temporary, path)
    except OSError as error:
        for done, backup in backups.items():
            if backup is not None:
                os.replace(backup, done)
            elif done.exists():
                os.unlink(done)
        raise UserError(f"{path}: cannot write ({error.strerror or error})") from None
    for backup in backups.values():
        if backup is not None:
            os.unlink(backup)
