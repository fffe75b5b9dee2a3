"""Write new muscle values into an MJCF file, changing no other byte.

An optimized MuJoCo muscle gets ``lengthrange="LT + r0 L0  LT + r1 L0"`` on its
actuator element (range kept), and ``force`` when forces were scaled: the
attribute's value is replaced in place, or added to the element when the
value came from a default class or MuJoCo computed it
(muscleopt.io.xml_edit.write_attribute_values).

A muscle whose actuator is defined in an ``<include>``d file (every MyoSuite
model) is written by ``write_mjcf_files``: the output is the top-level file
with only the ``file=`` of the ``<include>`` holding the actuators redirected
(its file name, not its folder) to a copy of the included file with its
lengthrange (and force) attributes edited, written next to the original as
``<output stem>_<included name>``; an included file that includes the edited
one is copied too, with only that ``file=`` redirected. MuJoCo resolves an
include against the top-level file's folder first (then the including
file's), and meshdir against the top-level file's folder; so the output must
be in the target's folder, and each copy sits where its original is: every
path that is not redirected then resolves as before. An included file outside
the target's folder (an absolute or ../ include, e.g. into an installed
package) is copied next to the output instead, and refused in one line if it
includes a file found only beside it. ``write_mjcf_parameters`` (one
file, no output name) still refuses them in one line. Units: metres, newtons.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Mapping

from muscleopt.errors import ModelError, UserError
from muscleopt.io.files import read_regular
from muscleopt.io.xml_edit import format_value, write_attribute_values
from muscleopt.model.description import Model

ACTUATOR_ELEMENTS = ("muscle", "general")
# The root element of an included file: MyoSuite's are <mujocoinclude>.
INCLUDED_ROOTS = ("mujoco", "mujocoinclude")


def _actuators_of(path: str, roots: tuple[str, ...] = ("mujoco",)):
    def actuators(root) -> dict[str, object]:
        """The named <muscle> and <general> elements of the file's <actuator> sections."""
        if not isinstance(root.tag, str) or root.tag not in roots:
            raise ModelError(f"not an MJCF model (root element is <{root.tag}>, expected "
                             "<mujoco>)", path, root.sourceline)
        found = {}
        for section in root.iter("actuator"):
            for node in section:
                if isinstance(node.tag, str) and node.tag in ACTUATOR_ELEMENTS \
                        and node.get("name") is not None:
                    found.setdefault(node.get("name"), node)
        return found
    return actuators


def lengthrange_text(muscle, optimal_length: float, tendon_length: float) -> str:
    """MuJoCo's lengthrange for L0 and LT: LT + range L0."""
    low, high = muscle.properties["range"]
    return f"{format_value(tendon_length + low * optimal_length)} " \
           f"{format_value(tendon_length + high * optimal_length)}"


def mjcf_attribute_values(model: Model, values: Mapping[str, Mapping[str, float]],
                          elements: Mapping[str, object],
                          file: str | None = None) -> dict[str, dict[str, str]]:
    """{actuator: {attribute: text}} for the new values of each muscle."""
    out = {}
    for name, new in values.items():
        muscle = model.muscles[name]
        attributes = {}
        if "optimal_fiber_length" in new or "tendon_slack_length" in new:
            attributes["lengthrange"] = lengthrange_text(
                muscle, new.get("optimal_fiber_length", muscle.optimal_fiber_length),
                new.get("tendon_slack_length", muscle.tendon_slack_length))
        if "max_isometric_force" in new:
            element = elements.get(name)
            if element is not None and element.tag == "general":
                # A <general> muscle's force is gainprm[2] (active, mju_muscleGain) and
                # biasprm[2] (passive, mju_muscleBias): both, every other entry kept.
                for attribute in ("gainprm", "biasprm"):
                    attributes[attribute] = _with_force(element.get(attribute),
                                                        muscle.properties[attribute],
                                                        new["max_isometric_force"])
            else:
                attributes["force"] = format_value(new["max_isometric_force"])
        out[name] = attributes
    return out


def _with_force(text: str | None, compiled, force: float) -> str:
    """A gainprm/biasprm text with its third entry (force) replaced: the
    element's own numbers as written where it has the attribute, else (the
    values came from a default class) the compiled ones."""
    numbers = text.split() if text is not None else [format_value(v) for v in compiled]
    if len(numbers) < 3:  # MuJoCo fills the entries not written with zeros
        numbers += [format_value(v) for v in compiled[len(numbers):3]]
    numbers[2] = format_value(force)
    return " ".join(numbers)


def write_mjcf_parameters(model: Model, values: Mapping[str, Mapping[str, float]]) -> bytes:
    """The bytes of the model's file with each muscle's new values."""
    from muscleopt.io.xml import parse_xml_bytes

    path = model.file
    data = read_regular(path)
    elements = _actuators_of(path)(parse_xml_bytes(data, path).getroot())
    elsewhere = [name for name in values if name not in elements]
    if elsewhere:
        includes = [node.get("file") for node in parse_xml_bytes(data, path).getroot().iter("include")]
        where = f" (it includes {', '.join(map(str, includes))})" if includes else ""
        more = f" and {len(elsewhere) - 1} more" if len(elsewhere) > 1 else ""
        raise ModelError(f"muscle {elsewhere[0]!r}{more} is not defined in this file but in an "
                         f"included one{where}; muscleopt edits one file: move the <actuator> "
                         f"section into {Path(path).name}, or flatten the model "
                         "(mujoco.MjSpec.from_file(...).to_xml())", path)
    return write_attribute_values(data, path, _actuators_of(path),
                                  mjcf_attribute_values(model, values, elements))


# -- muscles in included files ------------------------------------------------------------

def _includes(path: Path, top_folder: Path) -> list[tuple[int, Path | None]]:
    """(index among the file's <include> elements, the file it names) of each
    <include> of ``path``, resolved as MuJoCo does: against the top-level
    file's folder first, then the including file's (None if neither has it)."""
    from muscleopt.io.xml import parse_xml_bytes

    root = parse_xml_bytes(read_regular(path), str(path)).getroot()
    found = []
    for index, node in enumerate(root.iter("include")):
        name = node.get("file")
        candidates = [] if not name else [top_folder / name, path.parent / name]
        resolved = next((c for c in candidates if c.is_file()), None)
        # abspath, not realpath: a copy goes where the include's value points (beside a symlink).
        found.append((index, None if resolved is None else Path(os.path.abspath(resolved))))
    return found


def _include_tree(top: Path):
    """The files of the model, each with its includes, in document order
    (MuJoCo includes a file once)."""
    tree: dict[Path, list[tuple[int, Path | None]]] = {}

    def walk(path: Path) -> None:
        if path in tree:
            return
        tree[path] = _includes(path, top.parent)
        for _, child in tree[path]:
            if child is not None:
                walk(child)

    walk(top)
    return tree


def _owners(top: Path, tree, names) -> dict[str, Path]:
    """The file whose <actuator> section defines each named actuator (the
    first in document order, as MuJoCo reads them)."""
    owner: dict[str, Path] = {}
    seen: set[Path] = set()

    def walk(path: Path) -> None:
        from muscleopt.io.xml import parse_xml_bytes
        if path in seen:
            return
        seen.add(path)
        root = parse_xml_bytes(read_regular(path), str(path)).getroot()
        for name in _actuators_of(str(path), INCLUDED_ROOTS)(root):
            owner.setdefault(name, path)
        for _, child in tree[path]:
            if child is not None:
                walk(child)

    walk(top)
    return {name: owner[name] for name in names if name in owner}


def _copy_name(output: Path, included: Path, top_folder: Path) -> Path:
    """Next to the original when it is in the target's folder or below, so
    that every relative path in it resolves as before; else (an absolute or
    ../ include, e.g. into an installed package) next to the output."""
    name = f"{Path(output).stem}_{included.name}"
    if top_folder in included.parents:
        return included.with_name(name)
    return Path(output).with_name(name)


def _outside(copy: Path, original: Path) -> bool:
    return copy.parent != original.parent


def _copied(model: Model):
    """(top-level file, include tree, owner of each muscle's actuator, the
    included files that must be copied: those holding a muscle's actuator and
    the files that include them)."""
    top = Path(os.path.abspath(model.file))
    tree = _include_tree(top)
    owner = _owners(top, tree, model.muscles)
    parents: dict[Path, set[Path]] = {}
    for path, children in tree.items():
        for _, child in children:
            if child is not None:
                parents.setdefault(child, set()).add(path)
    copied: list[Path] = []
    pending = [path for path in dict.fromkeys(owner.values()) if path != top]
    while pending:
        path = pending.pop(0)
        if path not in copied:
            copied.append(path)
            pending.extend(p for p in sorted(parents.get(path, ())) if p != top)
    return top, tree, owner, [path for path in tree if path in copied]


def muscles_in_included_files(model: Model) -> bool:
    """Whether some of the model's muscle actuators live in included files."""
    return bool(_copied(model)[3])


def mjcf_included_outputs(model: Model, output) -> dict[Path, Path]:
    """{included file: its copy} for the files ``write_mjcf_files`` writes
    besides ``output`` (empty when the model's muscles are all in its own
    file). Refuses, in one line, an output outside the target's folder."""
    top, tree, _, copied = _copied(model)
    if not copied:
        return {}
    output = Path(output)
    folder = Path(os.path.realpath(output.parent if str(output.parent) else "."))
    if folder != Path(os.path.realpath(top.parent)):
        raise UserError(f"{output}: write the output next to the target ({top.parent}): "
                        f"muscle actuators live in the included file {copied[-1].name}, "
                        "and the output's includes and meshdir resolve from its folder")
    copies = {path: _copy_name(output, path, top.parent) for path in copied}
    for path, copy in copies.items():
        if not _outside(copy, path):
            continue
        for index, child in tree[path]:
            if child is not None and child not in copies and \
                    not (top.parent / _given_includes(path)[index]).is_file():
                raise UserError(f"{path}: includes {child.name} relative to its own folder, "
                                f"which its copy {copy} (outside that folder) could not find: "
                                "flatten the model (mujoco.MjSpec.from_file(...).to_xml())")
    return copies


def _given_includes(path: Path) -> list[str]:
    """The ``file=`` values of a file's <include> elements."""
    from muscleopt.io.xml import parse_xml_bytes
    root = parse_xml_bytes(read_regular(path), str(path)).getroot()
    return [node.get("file") for node in root.iter("include")]


def _renamed(value: str, name: str) -> str:
    """An include's ``file=`` value naming ``name`` in the same folder."""
    folder = max(value.rfind("/"), value.rfind("\\"))
    return value[:folder + 1] + name


def write_mjcf_files(model: Model, values: Mapping[str, Mapping[str, float]],
                     output) -> list[tuple[Path, bytes]]:
    """(path, bytes) of each file of the output: ``output`` first (the
    target's top-level file), then the copies of included files, each with
    only its muscles' attributes and the ``file=`` of its redirected includes
    changed."""
    from muscleopt.io.xml import parse_xml_bytes

    copies = mjcf_included_outputs(model, output)
    if not copies:
        return [(Path(output), write_mjcf_parameters(model, values))]
    top, tree, owner, _ = _copied(model)
    elsewhere = [name for name in values if name not in owner]
    if elsewhere:
        raise ModelError(f"muscle {elsewhere[0]!r}: no <muscle> or <general> actuator of this "
                         "name in the model's files", model.file)
    files = []
    for path in [top, *copies]:
        data = read_regular(path)
        find_actuators = _actuators_of(str(path), INCLUDED_ROOTS)
        redirected = {index: (child, copies[child]) for index, child in tree[path]
                      if child in copies}
        root = parse_xml_bytes(data, str(path)).getroot()
        given = [node.get("file") for node in root.iter("include")]

        def owners(root, find_actuators=find_actuators, redirected=redirected):
            found = dict(find_actuators(root))
            for index, node in enumerate(root.iter("include")):
                if index in redirected:
                    found[f"<include> {index}"] = node
            return found

        elements = find_actuators(root)
        mine = {name: new for name, new in values.items() if owner[name] == path}
        edits = mjcf_attribute_values(model, mine, elements, str(path))
        # A copy beside its original: only the name changes, found the same way. A copy
        # beside the output: its name, found from the top-level folder (the output's).
        edits.update({f"<include> {index}": {"file": copy.name if _outside(copy, original)
                                             else _renamed(given[index], copy.name)}
                      for index, (original, copy) in redirected.items()})
        written = write_attribute_values(data, str(path), owners, edits)
        files.append((Path(output) if path == top else copies[path], written))
    return files
