"""Safe XML parsing and atomic file writing.

XML is parsed without entity expansion, DTD loading or network access: a
model file is data, never a program.
"""
from __future__ import annotations

import os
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
        line = error.lineno if error.lineno else None
        message = error.msg if hasattr(error, "msg") and error.msg else str(error)
        raise ModelError(f"not well-formed XML ({message})", name, line) from None
    except ValueError as error:
        raise ModelError(f"not XML ({error})", name) from None
    docinfo = tree.docinfo
    if docinfo.internalDTD is not None or docinfo.externalDTD is not None or _has_entities(tree):
        raise ModelError("refusing an XML file with a DTD or entity declarations "
                         "(entities are never expanded)", name, 1)
    return tree


def _has_entities(tree) -> bool:
    return any(isinstance(node, etree._Entity) for node in tree.iter())


def write_atomically(path: str | os.PathLike, data: bytes, *, force: bool = True) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder
    and a rename, so that a failure never leaves a partial file and an
    existing file is replaced only by a complete one."""
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise UserError(f"{path}: the folder {folder} does not exist")
    if path.exists() and not force:
        raise UserError(f"{path}: exists (use --force to overwrite)")
    handle, temporary = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(handle, "wb") as stream:
            stream.write(data)
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(temporary, path)
    except BaseException:
        try:
            os.unlink(temporary)
        except FileNotFoundError:
            pass
        raise
