"""The model formats muscleopt reads and writes: one table.

Each format is a module with a reader ``read(path, muscles_file=None) ->
Model`` and a writer ``write(model, values) -> bytes`` (the file the model
was read from with new muscle values, every other byte kept; XML formats use
muscleopt.io.xml_edit). Adding a format is that module plus one line in
``FORMATS``; ``read_model``, ``write_parameters`` and the default output name
find it here.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Mapping

from muscleopt.errors import UserError
from muscleopt.model.description import Model


@dataclass(frozen=True)
class ModelFormat:
    """A file format of models: the file name suffixes it is read from, the
    ``Model.format`` names its reader gives, and its reader and writer."""
    name: str
    suffixes: tuple[str, ...]                # lower case, with the dot
    model_formats: tuple[str, ...]           # Model.format values its reader gives
    read: Callable[..., Model]               # (path, muscles_file=None) -> Model
    write: Callable[[Model, Mapping[str, Mapping[str, float]]], bytes]
    # The file whose copy receives the new values: the target itself, or a
    # sidecar file (the URDF's muscles file) when one is given.
    edited_file: Callable[[Path, Path | None], Path]
    # The root elements of its files: when several formats share a suffix
    # (.xml), or the suffix is none of theirs, the file's root element decides.
    root_elements: tuple[str, ...] = ()


def _read_osim(path, muscles_file=None) -> Model:
    from muscleopt.io.formats.osim import read_osim
    if muscles_file is not None:
        raise UserError(f"{path}: --muscles-file applies to URDF models only")
    return read_osim(path)


def _write_osim(model: Model, values) -> bytes:
    from muscleopt.io.formats.osim_write import write_osim_model
    return write_osim_model(model, values)


def _read_urdf(path, muscles_file=None) -> Model:
    from muscleopt.io.formats.urdf import read_urdf
    return read_urdf(path, muscles_file)


def _write_urdf(model: Model, values) -> bytes:
    from muscleopt.io.formats.urdf import write_urdf_parameters
    return write_urdf_parameters(model, values)


def _read_mjcf(path, muscles_file=None) -> Model:
    from muscleopt.io.formats.mjcf import read_mjcf
    return read_mjcf(path, muscles_file)


def _write_mjcf(model: Model, values) -> bytes:
    from muscleopt.io.formats.mjcf_write import write_mjcf_parameters
    return write_mjcf_parameters(model, values)


def _the_target(target: Path, muscles_file: Path | None) -> Path:
    return target


def _sidecar_or_target(target: Path, muscles_file: Path | None) -> Path:
    return muscles_file if muscles_file is not None else target


# The first format of a suffix reads such files whose root element is no
# format's (OpenSim's reader then says what the file is not).
FORMATS: tuple[ModelFormat, ...] = (
    ModelFormat("OpenSim", (".osim", ".xml"), ("osim3", "osim4"), _read_osim, _write_osim,
                _the_target, root_elements=("OpenSimDocument",)),
    ModelFormat("URDF with muscles", (".urdf", ".xml"), ("urdf",), _read_urdf, _write_urdf,
                _sidecar_or_target, root_elements=("robot",)),
    ModelFormat("MuJoCo (MJCF)", (".xml",), ("mjcf",), _read_mjcf, _write_mjcf, _the_target,
                root_elements=("mujoco",)),
)


def _expected() -> str:
    suffixes = list(dict.fromkeys(s for f in FORMATS for s in f.suffixes))
    roots = [f"<{root}>" for f in FORMATS for root in f.root_elements]
    return f"a name ending in {' or '.join(suffixes)}, or a root element {' or '.join(roots)}"


def format_of_file(path) -> ModelFormat:
    """The format of a model file, by its name's suffix; where formats share
    the suffix (.xml) or none has it, by the file's root element (read
    cheaply, without a parse): <OpenSimDocument> OpenSim, <robot> URDF,
    <mujoco> MJCF."""
    suffix = Path(path).suffix.lower()
    candidates = [entry for entry in FORMATS if suffix in entry.suffixes]
    if len(candidates) == 1:
        return candidates[0]
    from muscleopt.io.formats.mjcf import root_element
    root = root_element(path)
    chosen = [entry for entry in (candidates or FORMATS) if root in entry.root_elements]
    if chosen:
        return chosen[0]
    if candidates:
        return candidates[0]
    raise UserError(f"{path}: unknown model format (expected {_expected()})")


def format_of_model(model: Model) -> ModelFormat:
    """The format a ``Model`` was read from."""
    for entry in FORMATS:
        if model.format in entry.model_formats:
            return entry
    raise UserError(f"{model.file}: cannot write models of format {model.format}")


def default_output_path(target, muscles_file=None, designs: str = "N10",
                        beside_target: bool = False) -> Path:
    """Where ``scale`` writes the optimized model when not told:
    ``<stem>_opt_<designs><suffix>`` of the edited file (the target, or the
    sidecar muscles file when the format keeps muscles in one), in the
    current folder, or next to the edited file with ``beside_target`` (an
    MJCF model whose muscles live in included files: its copies must resolve
    their includes from there); ``designs`` says how the poses were chosen
    (``muscleopt.mapping.design.design_label``: N10, S65536, N10_S65536)."""
    target = Path(target)
    edited = format_of_file(target).edited_file(
        target, None if muscles_file is None else Path(muscles_file))
    name = f"{edited.stem}_opt_{designs}{edited.suffix}"
    return edited.with_name(name) if beside_target else Path(name)
