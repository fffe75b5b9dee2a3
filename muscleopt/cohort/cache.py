"""An on-disk cache of reference plans, so that a cohort (or the next run of
``scale``) samples and equilibrates the reference once.

An entry holds only plain data: one ``.npz`` file (read with
``allow_pickle=False``) of the plan's arrays plus a JSON document (spans,
groups, scalars) and a SHA-256 checksum over both, so a cache file can never
run code and a truncated or tampered entry is detected and recomputed. The
model description is not stored: it is read again from the reference file,
whose content is part of the key. The key covers the reference file's bytes
(and its muscles file), every ``ScaleSettings`` field, the muscleopt version
and the entry format. Entries are written to a temporary file and renamed
into place, so concurrent runs writing the same entry are safe.

``plan_to_data``/``plan_from_data`` are the one place that knows how a
``ReferencePlan`` becomes arrays and back. Units: as in the plan (metres,
radians).
"""
from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import os
import re
import stat
import sys
import tempfile
import time
import warnings
import zipfile
from pathlib import Path
from typing import Callable, Mapping

import numpy as np

from muscleopt import __version__
from muscleopt.errors import UserError
from muscleopt.io.files import file_kind, new_file_mode, open_regular
from muscleopt.io.limits import (MAX_CACHE_DOCUMENT_BYTES, MAX_CACHE_DOCUMENT_DEPTH,
                                 MAX_CACHE_ENTRY_BYTES)
from muscleopt.mapping.sampling import ReferenceSample, minimum_normalized_fiber_length
from muscleopt.mapping.scale import ReferencePlan, plan_layout, plan_reference
from muscleopt.mapping.settings import ScaleSettings

# Bump when the layout of an entry changes: old entries then simply miss.
ENTRY_FORMAT = 4
ENTRY_PREFIX, ENTRY_SUFFIX = "plan-", ".npz"
_META, _CHECKSUM = "__meta__", "__checksum__"
# The per-pose arrays of a ReferenceSample, stored as they are.
_SAMPLE_ARRAYS = tuple(f.name for f in dataclasses.fields(ReferenceSample)
                       if f.name not in ("muscle", "design", "minimum_normalized_fiber_length",
                                         "not_converged"))


class CorruptEntry(Exception):
    """A cache entry that cannot be trusted (truncated, tampered, foreign)."""


def default_cache_dir() -> Path:
    """$MUSCLEOPT_CACHE_DIR, else the user's cache directory: $XDG_CACHE_HOME
    or ~/.cache on Linux, ~/Library/Caches on macOS, %LOCALAPPDATA% on
    Windows; with a ``muscleopt`` folder inside."""
    explicit = os.environ.get("MUSCLEOPT_CACHE_DIR")
    if explicit:
        return Path(explicit)
    if sys.platform == "win32" and os.environ.get("LOCALAPPDATA"):
        return Path(os.environ["LOCALAPPDATA"]) / "muscleopt" / "Cache"
    if sys.platform == "darwin":
        return Path.home() / "Library" / "Caches" / "muscleopt"
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "muscleopt"


def _file_digest(path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as stream:
        for block in iter(lambda: stream.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _included_files(reference) -> list:
    """The files the reference includes (MJCF <include>), which the plan depends on too."""
    from muscleopt.io.formats.mjcf import included_files
    return included_files(reference)


def settings_data(settings: ScaleSettings) -> dict:
    """Every ScaleSettings field as JSON-ready data (tuples become lists)."""
    return json.loads(json.dumps(dataclasses.asdict(settings)))


def plan_key(reference, settings: ScaleSettings, muscles_file=None) -> str:
    """The entry's key: what the plan depends on, hashed."""
    described = {
        "format": ENTRY_FORMAT, "muscleopt": __version__,
        "reference": _file_digest(reference),
        "included": [_file_digest(f) for f in _included_files(reference)],
        "muscles_file": _file_digest(muscles_file) if muscles_file is not None else None,
        "settings": settings_data(settings),
    }
    return hashlib.sha256(json.dumps(described, sort_keys=True).encode()).hexdigest()


# -- a plan as plain data, and back -------------------------------------------------------------

def plan_to_data(plan: ReferencePlan) -> tuple[dict, dict[str, np.ndarray]]:
    """The plan without its model: a JSON-ready document and named arrays.
    The arrays of all samples (and of all grid designs) are concatenated, one
    array per field, with each sample's slice in the document: an entry holds
    a dozen arrays rather than a thousand, which keeps loading fast. A Sobol
    design is stored as its parameters (its rows are recomputed exactly)."""
    groups, grid_values, group_of, offset = [], [], {}, 0
    for index, (coordinates, muscles) in enumerate(plan.groups.items()):
        design = plan.designs[coordinates]
        slices = []
        for values in design.values:
            values = np.asarray(values)
            slices.append([offset, offset + values.size])
            grid_values.append(values)
            offset += values.size
        groups.append({"coordinates": list(coordinates), "muscles": list(muscles),
                       "design": {"coordinates": list(design.coordinates), "kind": design.kind,
                                  "size": int(design.size),
                                  "ranges": [list(map(float, r)) for r in design.ranges],
                                  "values": slices, "seed": int(design.seed)}})
        for name in muscles:
            group_of[name] = index
    samples, columns, offset = [], {}, 0
    for name, sample in plan.samples.items():
        size = np.asarray(sample.musculotendon_length).size
        samples.append({"muscle": name, "group": group_of[name], "poses": [offset, offset + size],
                        "minimum_normalized_fiber_length": sample.minimum_normalized_fiber_length,
                        "not_converged": int(sample.not_converged)})
        offset += size
        for field in _SAMPLE_ARRAYS:
            columns.setdefault(field, []).append(np.asarray(getattr(sample, field)))
    arrays = {f"samples_{field}": np.concatenate(parts) for field, parts in columns.items()}
    arrays["grid_values"] = np.concatenate(grid_values) if grid_values else np.zeros(0)
    spans = {name: {"coordinates": list(span.coordinates),
                    "skipped": [list(pair) for pair in span.skipped]}
             for name, span in plan.spans.items()}
    meta = {"muscles": list(plan.muscles), "spans": spans, "groups": groups, "samples": samples}
    return meta, arrays


def plan_from_data(model, settings: ScaleSettings, meta: Mapping, arrays: Mapping[str, np.ndarray],
                   seconds: float = 0.0) -> ReferencePlan:
    """The inverse of ``plan_to_data``, given the reference model read again.
    Nothing stored is taken on trust: the layout (muscles, spans, groups,
    designs) is recomputed from the model and the settings (cheap: no
    equilibrium) and must equal the stored one exactly; the samples must have
    the designs' sizes, float64 and bool arrays, finite values wherever a pose
    is used and the used poses must obey the settings' rules. Any doubt is a
    ``CorruptEntry``. The plan is built from the recomputed layout."""
    layout = plan_layout(model, settings)
    expected_meta, _ = plan_to_data(ReferencePlan(model, settings, layout.muscles, layout.spans,
                                                  layout.groups, layout.designs, {}, 0.0))
    for name in ("muscles", "spans", "groups"):
        if meta.get(name) != expected_meta[name]:
            raise CorruptEntry(f"its {name} are not those of the reference and the settings")
    grid_values = [np.asarray(v, dtype=float) for d in layout.designs.values() for v in d.values]
    expected_grid = np.concatenate(grid_values) if grid_values else np.zeros(0)
    stored_grid = arrays.get("grid_values")
    if (not isinstance(stored_grid, np.ndarray) or stored_grid.dtype != np.float64
            or not np.array_equal(stored_grid, expected_grid)):
        raise CorruptEntry("its grid values are not those of the settings")
    sampled = [(name, index) for index, muscles in enumerate(layout.groups.values())
               for name in muscles]
    design_list = list(layout.designs.values())
    stored = meta.get("samples")
    if not isinstance(stored, list) or len(stored) != len(sampled):
        raise CorruptEntry(f"{_count(stored)} samples for {len(sampled)} sampled muscles")
    total = sum(design_list[index].size for _, index in sampled)
    expected_names = {f"samples_{field}" for field in _SAMPLE_ARRAYS} | {"grid_values"}
    if set(arrays) != expected_names:
        raise CorruptEntry("its arrays are not a plan's")
    columns = {}
    for field in _SAMPLE_ARRAYS:
        array = arrays[f"samples_{field}"]
        dtype = np.bool_ if field == "used" else np.float64
        if array.dtype != dtype or array.shape != (total,):
            raise CorruptEntry(f"{field} is {array.dtype}{list(array.shape)}, not "
                               f"{np.dtype(dtype)}[{total}]")
        columns[field] = array
    used_all = columns["used"]
    for field, array in columns.items():
        if field != "used" and not np.all(np.isfinite(array[used_all])):
            raise CorruptEntry(f"{field} is not finite at a used pose")
    samples, offset = {}, 0
    fiber_range = settings.fiber_range
    for sample, (name, index) in zip(stored, sampled):
        design = design_list[index]
        muscle = model.muscles[name]
        lowest = minimum_normalized_fiber_length(muscle.pennation_angle_at_optimal)
        poses = [offset, offset + design.size]
        if (not isinstance(sample, dict) or sample.get("muscle") != name
                or sample.get("group") != index or sample.get("poses") != poses
                or sample.get("minimum_normalized_fiber_length") != lowest
                or type(sample.get("not_converged")) is not int
                or not 0 <= sample["not_converged"] <= design.size):
            raise CorruptEntry(f"the sample of {name} is not the plan's")
        window = slice(*poses)
        column = {field: columns[field][window] for field in _SAMPLE_ARRAYS}
        fiber = column["normalized_fiber_length"][column["used"]]
        if not np.all(fiber > lowest) or (fiber_range is not None and not np.all(
                (fiber >= fiber_range[0]) & (fiber <= fiber_range[1]))):
            raise CorruptEntry(f"the sample of {name} uses poses its rules drop")
        samples[name] = ReferenceSample(
            muscle=name, design=design, minimum_normalized_fiber_length=lowest,
            not_converged=sample["not_converged"], **column)
        offset += design.size
    return ReferencePlan(model, settings, layout.muscles, layout.spans, layout.groups,
                         layout.designs, samples, seconds)


def _count(value) -> str:
    return str(len(value)) if isinstance(value, list) else "no list of"


# -- entries on disk ------------------------------------------------------------------------------

def _checksum(key: str, meta_bytes: bytes, arrays: Mapping[str, np.ndarray]) -> str:
    """SHA-256 over the key (what the entry claims to be: the reference's content and the
    settings, hashed), the document, and each array's name, dtype, shape and bytes."""
    digest = hashlib.sha256(f"{key}\0".encode())
    digest.update(meta_bytes)
    for name in sorted(arrays):
        array = np.ascontiguousarray(arrays[name])
        digest.update(f"\0{name}\0{array.dtype.str}\0{array.shape}\0".encode())
        digest.update(array.tobytes())
    return digest.hexdigest()


def entry_path(cache_dir, key: str) -> Path:
    return Path(cache_dir) / f"{ENTRY_PREFIX}{key}{ENTRY_SUFFIX}"


def entry_bytes(key: str, meta: dict, arrays: Mapping[str, np.ndarray]) -> bytes:
    meta = dict(meta, key=key)
    meta_bytes = json.dumps(meta, sort_keys=True).encode()
    checksum = _checksum(key, meta_bytes, arrays)
    buffer = io.BytesIO()
    np.savez(buffer, **{_META: np.frombuffer(meta_bytes, dtype=np.uint8),
                        _CHECKSUM: np.frombuffer(checksum.encode(), dtype=np.uint8)}, **arrays)
    return buffer.getvalue()


# What an entry's arrays may be: 1-D, of these dtypes (np.savez of the plan's arrays).
_DTYPES = {np.dtype("<f8"), np.dtype("|b1"), np.dtype("|u1")}
_MEMBER = re.compile(r"[A-Za-z_]{1,64}\.npy")
_MAX_MEMBERS = 64


def _stored_arrays(stream, size: int) -> dict[str, np.ndarray]:
    """The arrays of an entry's zip archive, read without trusting it: only
    uncompressed members (np.savez writes no other), so what is read is
    bounded by the file's size; each header checked (1-D, a known dtype, as
    many bytes as it says) before its data are read."""
    with zipfile.ZipFile(stream) as archive:
        members = archive.infolist()
        if len(members) > _MAX_MEMBERS:
            raise CorruptEntry(f"{len(members)} members")
        names = set()
        for member in members:
            if member.compress_type != zipfile.ZIP_STORED or member.file_size != member.compress_size:
                raise CorruptEntry(f"{member.filename[:80]!r} is compressed (muscleopt "
                                   "stores none)")
            if not _MEMBER.fullmatch(member.filename) or member.filename in names:
                raise CorruptEntry(f"an unexpected member {member.filename[:80]!r}")
            names.add(member.filename)
        if sum(m.file_size for m in members) > size:
            raise CorruptEntry("its members are larger than the file")
        arrays = {}
        for member in members:
            with archive.open(member) as data:
                version = np.lib.format.read_magic(data)
                if version == (1, 0):
                    shape, fortran, dtype = np.lib.format.read_array_header_1_0(data)
                elif version == (2, 0):
                    shape, fortran, dtype = np.lib.format.read_array_header_2_0(data)
                else:
                    raise CorruptEntry(f"{member.filename}: .npy version {version}")
                header = data.tell()
                if dtype not in _DTYPES or len(shape) != 1:
                    raise CorruptEntry(f"{member.filename}: a {dtype} array of shape {shape}")
                count = shape[0] * dtype.itemsize
                if count != member.file_size - header:
                    raise CorruptEntry(f"{member.filename}: {member.file_size - header} bytes "
                                       f"for {shape[0]} values")
                buffer = bytearray(count)
                if data.readinto(buffer) != count:
                    raise CorruptEntry(f"{member.filename}: truncated")
            arrays[member.filename[:-4]] = np.frombuffer(buffer, dtype=dtype)
    return arrays


def _depth(value, limit: int) -> bool:
    """Whether a JSON value nests at most ``limit`` levels."""
    if limit < 0:
        return False
    if isinstance(value, dict):
        return all(_depth(v, limit - 1) for v in value.values())
    if isinstance(value, list):
        return all(_depth(v, limit - 1) for v in value)
    return True


def read_entry(path, key: str | None = None) -> tuple[dict, dict[str, np.ndarray]]:
    """The verified document and arrays of an entry; ``CorruptEntry`` if it
    is not a regular file, is larger than ``MAX_CACHE_ENTRY_BYTES``, is
    unreadable, fails its checksum or belongs to another key. ``key`` None
    (``cache info``) takes the key the entry's name claims."""
    key = key if key is not None else Path(path).name[len(ENTRY_PREFIX):-len(ENTRY_SUFFIX)]
    try:
        stream = open_regular(path, "cache entry")  # without blocking: a FIFO is refused
    except UserError as error:
        raise CorruptEntry(str(error).split(": ", 1)[-1]) from None
    with stream:
        size = os.fstat(stream.fileno()).st_size
        if size > MAX_CACHE_ENTRY_BYTES:
            raise CorruptEntry(f"{size:,} bytes, more than the {MAX_CACHE_ENTRY_BYTES:,} an "
                               "entry may hold")
        try:
            arrays = _stored_arrays(stream, size)
            meta_bytes = arrays.pop(_META).tobytes()
            checksum = arrays.pop(_CHECKSUM).tobytes().decode("ascii")
        except CorruptEntry:
            raise
        except Exception as error:  # zipfile, numpy and decoding errors alike: not trusted
            raise CorruptEntry(f"unreadable ({type(error).__name__}: {error})") from None
    if len(meta_bytes) > MAX_CACHE_DOCUMENT_BYTES:
        raise CorruptEntry(f"a document of {len(meta_bytes):,} bytes")
    if _checksum(key, meta_bytes, arrays) != checksum:
        raise CorruptEntry("checksum mismatch")
    try:
        meta = json.loads(meta_bytes)
    except (ValueError, RecursionError) as error:
        raise CorruptEntry(f"unreadable document ({type(error).__name__})") from None
    if not isinstance(meta, dict) or not _depth(meta, MAX_CACHE_DOCUMENT_DEPTH):
        raise CorruptEntry("its document is not a plan's")
    if meta.get("key") != key:
        raise CorruptEntry("stored under another key")
    return meta, arrays


def write_entry(path: Path, data: bytes) -> None:
    """Temporary file in the same folder, then an atomic rename: a reader
    sees the old entry or the complete new one, never a part."""
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(handle, "wb") as stream:
            os.fchmod(stream.fileno(), new_file_mode())  # as every other output: the umask's
            stream.write(data)
        os.replace(temporary, path)
    except BaseException:
        try:
            os.unlink(temporary)
        except FileNotFoundError:
            pass
        raise


def _not_an_entry(path: Path) -> str:
    """What occupies an entry's name if not a regular file ("" when free or regular)."""
    try:
        mode = os.lstat(path).st_mode
    except OSError:  # missing, or a folder that cannot be: storing will say so
        return ""
    return "" if stat.S_ISREG(mode) else file_kind(mode)


def cached_plan(reference, settings: ScaleSettings, *, muscles_file=None, cache_dir=None,
                progress: Callable[[int, int], None] | None = None,
                warn: Callable[[str], None] | None = None,
                note: Callable[[str], None] | None = None,
                designs_known: Callable[[Mapping], None] | None = None,
                targets: int = 0) -> ReferencePlan:
    """The reference plan for ``settings``: loaded from ``cache_dir`` when a
    valid entry exists, else computed (and stored there). ``cache_dir=None``
    computes without a cache. ``warn`` receives problems with the cache (a
    corrupt entry, a folder that cannot be written), which never fail the
    run; ``note`` says whether the plan was loaded or computed;
    ``designs_known(designs)`` and ``targets`` as for ``plan_reference``
    (designs_known called once, for a loaded plan too)."""
    from muscleopt.io.models import read_model

    warn = warn or (lambda message: warnings.warn(message, stacklevel=3))
    started = time.perf_counter()
    model = read_model(reference, muscles_file)
    if not model.muscles:  # refused before any work (a cohort would fail every target)
        raise UserError(f"{model.file}: the reference has no muscles to map")
    if cache_dir is None:
        return plan_reference(model, settings, progress=progress, designs_known=designs_known,
                              targets=targets)
    key = plan_key(reference, settings, muscles_file)
    path = entry_path(cache_dir, key)
    foreign = _not_an_entry(path)
    if foreign:
        # Not a file muscleopt wrote (a FIFO, a folder, a link): never opened nor replaced.
        warn(f"cache entry {path} is {foreign}, not a regular file: computing the reference "
             "plan without the cache")
        plan = plan_reference(model, settings, progress=progress, designs_known=designs_known,
                          targets=targets)
        return dataclasses.replace(plan, seconds=time.perf_counter() - started)
    if os.path.lexists(path):
        try:
            meta, arrays = read_entry(path, key)
            plan = plan_from_data(model, settings, meta, arrays, time.perf_counter() - started)
        except CorruptEntry as error:
            warn(f"cache entry {path} is corrupt ({error}); recomputing it")
        else:
            if note:
                note(f"reference plan loaded from the cache ({path})")
            if designs_known is not None:
                designs_known(plan.designs)
            return plan
    plan = plan_reference(model, settings, progress=progress, designs_known=designs_known,
                          targets=targets)
    try:
        meta, arrays = plan_to_data(plan)
        meta["reference"] = str(reference)
        meta["settings"] = settings_data(settings)
        meta["created"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
        write_entry(path, entry_bytes(key, meta, arrays))
        if note:
            note(f"reference plan computed and stored in the cache ({path})")
    except OSError as error:
        warn(f"cannot store the reference plan in the cache {cache_dir} "
             f"({error.strerror or error}); continuing without it")
    return dataclasses.replace(plan, seconds=time.perf_counter() - started)


# -- info and clear -------------------------------------------------------------------------------

# Only files named as ``entry_path`` and ``write_entry`` name them are the cache's: nothing else
# in the folder is ever listed as an entry or removed.
_ENTRY_NAME = re.compile(rf"{re.escape(ENTRY_PREFIX)}[0-9a-f]{{64}}{re.escape(ENTRY_SUFFIX)}")
_TEMPORARY_NAME = re.compile(rf"\.{_ENTRY_NAME.pattern}\..+\.tmp")


@dataclasses.dataclass(frozen=True)
class CacheListing:
    """What a cache folder holds: entries, stale temporary files, and the
    names of anything else (never touched)."""

    entries: tuple[Path, ...]
    temporaries: tuple[Path, ...]
    others: tuple[str, ...]


def list_cache(cache_dir) -> CacheListing:
    """The cache folder's contents (empty when it does not exist); a
    ``UserError`` when it is a file or cannot be read. Entries are regular
    files with an entry's name (not links, not folders)."""
    folder = Path(cache_dir)
    if not os.path.lexists(folder):
        return CacheListing((), (), ())
    if not folder.is_dir():
        raise UserError(f"{folder}: not a cache folder "
                        f"({'a file' if folder.is_file() else 'not a folder'})")
    try:
        with os.scandir(folder) as listing:
            items = [(item.name, item.is_file(follow_symlinks=False)) for item in listing]
    except OSError as error:
        raise UserError(f"{folder}: cannot read the cache folder "
                        f"({error.strerror or error})") from None
    entries, temporaries, others = [], [], []
    for name, regular in sorted(items):
        if regular and _ENTRY_NAME.fullmatch(name):
            entries.append(folder / name)
        elif regular and _TEMPORARY_NAME.fullmatch(name):
            temporaries.append(folder / name)
        else:
            others.append(name)
    return CacheListing(tuple(entries), tuple(temporaries), tuple(others))


def cache_entries(cache_dir) -> list[Path]:
    return list(list_cache(cache_dir).entries)


def cache_info(cache_dir) -> dict:
    """The cache's folder, entries (reference, settings, size, created; or
    why an entry is corrupt) and total size in bytes."""
    entries = []
    for path in cache_entries(cache_dir):
        try:
            row = {"file": path.name, "bytes": path.stat().st_size}
        except FileNotFoundError:  # another run cleared it meanwhile
            continue
        try:
            meta, _ = read_entry(path)
            row.update(reference=meta.get("reference"), created=meta.get("created"),
                       settings=meta.get("settings"), muscles=len(meta.get("muscles", [])))
        except CorruptEntry as error:
            row["corrupt"] = str(error)
        entries.append(row)
    return {"directory": str(cache_dir), "entries": entries,
            "bytes": sum(row["bytes"] for row in entries)}


def clear_cache(cache_dir) -> int:
    """Remove every entry (and stale temporary files); the number of entries
    removed. A folder that holds other things but no entry is not a cache:
    refused (``UserError``), nothing removed. Other files beside entries stay."""
    folder = Path(cache_dir)
    listing = list_cache(folder)
    if listing.others and not (listing.entries or listing.temporaries):
        raise UserError(f"{folder}: not a muscleopt cache (no cache entries, {len(listing.others)} "
                        f"other {'item' if len(listing.others) == 1 else 'items'}); nothing "
                        "removed")
    for path in listing.entries + listing.temporaries:
        try:
            path.unlink(missing_ok=True)
        except OSError as error:
            raise UserError(f"{path}: cannot remove this cache file "
                            f"({error.strerror or error})") from None
    return len(listing.entries)
