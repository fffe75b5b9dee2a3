"""Fuzz the .osim reader and what reads it: mutate real models and check that
each mutation either gives a valid model or a clean user error.

    python benchmarks/fuzz.py --count 5000 --seed 1 [--models all|small] [--save DIR]
    python benchmarks/fuzz.py --resources     # large inputs: exit code, time, peak memory
    python benchmarks/fuzz.py --hostile       # the hostile-input test classes: run, clean, broken

A mutation deletes an element, empties or replaces a value (NaN, inf, huge,
negative, zero, words, wrong counts), swaps two values, duplicates an
element (duplicate names), renames an element's type, or renames or drops a
name; one to three of these per case. Each case is then

* valid: ``read_osim`` reads it, ``muscleopt inspect``'s description builds,
  the skeleton builds and the lengths of the unwrapped muscles at the
  default pose and random poses are finite (``--wrapped`` adds the wrapped
  muscles, ``--equilibrium`` the fiber-tendon equilibrium);
* a clean exit 2: a ``UserError`` (what the CLI prints as one line);
* a bug: any other exception, or a NaN length.

Cases are reproducible one by one: case i of seed s uses ``random.Random``
seeded with (s, i). Exit code 1 when a bug was found.
"""
from __future__ import annotations

import argparse
import copy
import random
import sys
import tempfile
import time
import traceback
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from lxml import etree

REPO = Path(__file__).resolve().parents[1]
SAMPLE_MODELS = REPO / "sample_models"
SHARED_MODELS = REPO.parent / "shared" / "models"
SMALL_SHARED = ("opensim-models/arm26.osim", "opensim-models/Tug_of_War_Millard.osim",
                "opensim-models/leg6dof9musc.osim", "opensim-models/gait10dof18musc.osim",
                "MuscleParamOptimizer-tests/test2_reference.osim")

# Elements the reader never looks at: mutating them tells nothing.
_IGNORED = {"Appearance", "FrameGeometry", "attached_geometry", "SurfaceProperties", "color",
            "opacity", "visible", "representation", "scale_factors", "Mesh", "mesh_file",
            "socket_frame", "texture", "credits", "publications", "gravity", "length_units",
            "force_units", "groups", "defaults"}

VALUES = ("NaN", "nan", "inf", "-inf", "1e308", "-1e308", "1e300", "1e12", "-1", "-0.5", "0",
          "1e-300", "abc", "", " ", "1 2", "1 2 3", "1 2 3 4 5 6 7", "true", "false", "-1 -1",
          "0 0", "2 1", "3.14159", "-3.14159", "1e6", "0x10", "1,5", "/bodyset/nowhere", "..",
          "/jointset/knee_r/knee_angle_r", "ground", "femur_r")
TYPE_NAMES = ("FooJoint", "BarMuscle", "WrapCone", "GCVSpline", "StepFunction", "Sine",
              "PinJoint", "SliderJoint", "WeldJoint", "BallJoint", "FreeJoint", "CustomJoint",
              "Thelen2003Muscle", "Millard2012EquilibriumMuscle", "Millard2012AccelerationMuscle",
              "RigidTendonMuscle", "DeGrooteFregly2016Muscle", "Schutte1993Muscle_Deprecated",
              "PathPoint", "ConditionalPathPoint", "MovingPathPoint", "WrapSphere", "WrapTorus",
              "WrapCylinder", "WrapEllipsoid", "WrapCylinderObst", "Constant", "LinearFunction",
              "SimmSpline", "NaturalCubicSpline", "PiecewiseLinearFunction", "PolynomialFunction",
              "MultiplierFunction", "PiecewiseConstantFunction", "Body", "Coordinate")


def model_paths(which: str = "small") -> list[Path]:
    paths = [SAMPLE_MODELS / "leg_reference.osim", SAMPLE_MODELS / "leg_target.osim"]
    if SHARED_MODELS.is_dir():
        if which == "all":
            paths += sorted(SHARED_MODELS.glob("*/*.osim"))
        elif which == "small":
            paths += [SHARED_MODELS / p for p in SMALL_SHARED if (SHARED_MODELS / p).exists()]
    return [p for p in paths if p.exists()]


class Source:
    """A model to mutate, with the paths of the elements worth mutating
    (found once: the mutated copies are located by path)."""

    def __init__(self, path: Path):
        self.path = path
        self.tree = etree.parse(str(path))
        self.elements = []
        stack = [(self.tree.getroot(), False)]
        while stack:
            node, ignored = stack.pop()
            if not isinstance(node.tag, str):
                continue
            ignored = ignored or node.tag in _IGNORED
            if not ignored and node.getparent() is not None:
                self.elements.append(self.tree.getpath(node))
            stack.extend((child, ignored) for child in node)
        self.elements.sort()
        nodes = {p: self.tree.xpath(p)[0] for p in self.elements}
        self.leaves = [p for p in self.elements
                       if not any(isinstance(c.tag, str) for c in nodes[p])] or self.elements
        self.named = [p for p in self.elements if nodes[p].get("name") is not None] or self.elements
        self.numeric = [p for p in self.leaves if _numbers(nodes[p].text) is not None] or self.leaves
        self.names = sorted({nodes[p].get("name") for p in self.named} - {None}) or ["x"]


def mutate(source: Source, rng: random.Random):
    """A copy of ``source``'s tree with one to three random mutations, and
    their descriptions."""
    tree = copy.deepcopy(source.tree)
    done = []

    def pick(paths):
        found = tree.xpath(rng.choice(paths))
        return found[0] if found else None

    for _ in range(rng.choice((1, 1, 1, 2, 3))):
        kind = rng.choice(("delete", "value", "value", "value", "swap", "duplicate", "retype",
                           "rename", "scale"))
        if kind == "delete":
            node = pick(source.elements)
            if node is not None and node.getparent() is not None:
                node.getparent().remove(node)
                done.append(f"delete <{node.tag}> (line {node.sourceline})")
        elif kind == "value":
            node = pick(source.leaves)
            if node is not None:
                value = rng.choice(VALUES)
                done.append(f"<{node.tag}> (line {node.sourceline}) {node.text!r} -> {value!r}")
                node.text = value
        elif kind == "swap":
            a, b = pick(source.leaves), pick(source.leaves)
            if a is not None and b is not None:
                a.text, b.text = b.text, a.text
                done.append(f"swap <{a.tag}> (line {a.sourceline}) and <{b.tag}> "
                            f"(line {b.sourceline})")
        elif kind == "duplicate":
            node = pick(source.named)
            if node is not None:
                node.addnext(copy.deepcopy(node))
                done.append(f"duplicate <{node.tag} name={node.get('name')!r}> "
                            f"(line {node.sourceline})")
        elif kind == "retype":
            node = pick(source.named)
            if node is not None:
                new = rng.choice(TYPE_NAMES)
                done.append(f"retype <{node.tag}> (line {node.sourceline}) -> <{new}>")
                node.tag = new
        elif kind == "rename":
            node = pick(source.named)
            if node is not None:
                choice = rng.choice(("other", "drop", "empty"))
                if choice == "drop":
                    node.attrib.pop("name", None)
                else:
                    node.set("name", rng.choice(source.names) if choice == "other" else "")
                done.append(f"rename <{node.tag}> (line {node.sourceline}): {choice}")
        elif kind == "scale":
            node = pick(source.numeric)
            values = _numbers(node.text) if node is not None else None
            if values is not None:
                factor = rng.choice((-1.0, 0.0, 1e-9, 1e9, 1e200, 3.0))
                node.text = " ".join(repr(v * factor) for v in values)
                done.append(f"<{node.tag}> (line {node.sourceline}) times {factor}")
    return tree, done


def _numbers(text):
    try:
        values = [float(v) for v in (text or "").split()]
    except ValueError:
        return None
    return values or None


@dataclass
class Outcome:
    kind: str  # "valid" | "user_error" | "bug"
    detail: str = ""


def check(path: Path, rng: np.random.Generator, wrapped: bool = False,
          equilibrium: bool = False, poses: int = 4) -> Outcome:
    """Read the model at ``path`` and use it as ``inspect`` and ``sample`` do."""
    from muscleopt.errors import UserError
    from muscleopt.mapping.inspection import describe, describe_text
    from muscleopt.io import read_osim
    from muscleopt.kinematics.skeleton import build_skeleton, coordinate_values
    from muscleopt.paths.length import musculotendon_lengths

    try:
        model = read_osim(path)
        describe_text(describe(model))
        skeleton = build_skeleton(model)
        given = {}
        for name, coordinate in model.coordinates.items():
            low, high = coordinate.range
            given[name] = np.concatenate([[coordinate.default_value],
                                          rng.uniform(low, high, poses - 1)])
        coordinates = coordinate_values(skeleton, given, poses)
        names = [n for n, m in model.muscles.items() if wrapped or not m.wraps]
        lengths = musculotendon_lengths(skeleton, coordinates, names)
        for name, values in lengths.items():
            if not np.all(np.isfinite(values)):
                return Outcome("bug", f"muscle {name}: length {values} is not finite")
        if equilibrium:
            from muscleopt.mechanics import equilibrate
            for name in names:
                state = equilibrate(model.muscles[name], lengths[name], 1.0)
                for column in ("normalized_fiber_length", "fiber_length", "tendon_length",
                               "pennation_angle", "tendon_force"):
                    values = np.asarray(getattr(state, column), dtype=float)
                    if not np.all(np.isfinite(values)):
                        return Outcome("bug", f"muscle {name}: equilibrium {column} {values} "
                                       "is not finite")
    except UserError as error:
        message = str(error)
        if "\n" in message or not message.strip():
            return Outcome("bug", f"UserError message is not one line: {message!r}")
        return Outcome("user_error", message)
    except Exception as error:  # noqa: BLE001 - every other exception is a finding
        frames = traceback.extract_tb(error.__traceback__)
        where = next((f"{Path(f.filename).name}:{f.lineno}" for f in reversed(frames)
                      if "muscleopt" in f.filename), "?")
        return Outcome("bug", f"{type(error).__name__} at {where}: {error}")
    return Outcome("valid")


def run(count: int, seed: int, which: str = "small", wrapped: bool = False,
        equilibrium: bool = False, save: Path | None = None, folder: Path | None = None,
        verbose: bool = False):
    """Run ``count`` cases; return (Counter of outcome kinds, list of bug descriptions)."""
    sources = [Source(p) for p in model_paths(which)]
    if not sources:
        raise SystemExit("no models to fuzz")
    outcomes: Counter = Counter()
    bugs = []
    with tempfile.TemporaryDirectory() as scratch:
        scratch = Path(folder or scratch)
        for i in range(count):
            rng = random.Random(f"{seed}/{i}")
            source = sources[i % len(sources)]
            path = source.path
            mutated, steps = mutate(source, rng)
            data = etree.tostring(mutated, xml_declaration=True, encoding="UTF-8")
            case = scratch / f"case{i}_{path.name}"
            case.write_bytes(data)
            outcome = check(case, np.random.default_rng([seed, i]), wrapped, equilibrium)
            outcomes[outcome.kind] += 1
            if outcome.kind == "bug":
                bugs.append(f"case {i} ({path.name}; {'; '.join(steps)}): {outcome.detail}")
                if save is not None:
                    save.mkdir(parents=True, exist_ok=True)
                    (save / case.name).write_bytes(data)
            if verbose:
                print(f"case {i} {path.name}: {outcome.kind} {outcome.detail}  [{'; '.join(steps)}]")
            case.unlink()
    return outcomes, bugs


# -- resource cases: large inputs through the command line, time and peak memory ------------

RESOURCE_RUNNER = """
import resource, sys
limit = int(sys.argv.pop(1))
resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
from muscleopt.cli import entry
code = entry(sys.argv[1:])
sys.stderr.write(f"@maxrss {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss}\\n")
sys.exit(code)
"""


def resource_cases(folder: Path):
    """(name, arguments, expected exit code) of inputs made by tests/hostile_inputs.py."""
    sys.path.insert(0, str(REPO / "tests"))
    import hostile_inputs as make

    reference, target = make.LEG_REFERENCE, make.LEG_TARGET
    yield "30 000 path points", ["scale", make.many_path_points(folder), target, "-o",
                                 folder / "o.osim"], 2
    yield "1.1 M junk elements", ["inspect", make.many_elements(folder)], 2
    yield "200 MB model (sparse)", ["inspect", make.huge_sparse_model(folder)], 2
    yield "2 M poses", ["sample", reference, "--poses", make.poses_rows(folder, 2_000_000, "p2m.csv"),
                        "-o", folder / "s.csv"], 2
    for rows in (10_000, 100_000):
        poses = make.poses_rows(folder, rows, f"p{rows}.csv")
        yield f"{rows:,} poses, 13 muscles", ["-q", "sample", reference, "--poses", poses, "-o",
                                              folder / f"s{rows}.csv"], 0
    yield "scale leg, N=10", ["-q", "scale", reference, target, "-o", folder / "leg.osim"], 0


def run_resources(memory: int, timeout: float) -> int:
    """Each resource case in its own process under an address-space limit:
    exit code, stderr lines, seconds, peak memory. Exit 1 if one misbehaves."""
    import subprocess

    failures = 0
    with tempfile.TemporaryDirectory() as scratch:
        for name, args, expected in resource_cases(Path(scratch)):
            started = time.perf_counter()
            try:
                done = subprocess.run([sys.executable, "-c", RESOURCE_RUNNER, str(memory),
                                       *map(str, args)], capture_output=True, text=True,
                                      timeout=timeout, env={**__import__("os").environ,
                                                            "PYTHONPATH": str(REPO)})
            except subprocess.TimeoutExpired:
                print(f"{name:<26} TIMEOUT after {timeout:.0f} s")
                failures += 1
                continue
            seconds = time.perf_counter() - started
            lines = done.stderr.splitlines()
            peak = next((int(l.split()[1]) for l in lines if l.startswith("@maxrss")), 0) / 1024
            messages = [l for l in lines if not l.startswith("@maxrss")]
            ok = done.returncode == expected and (expected == 0 or len(messages) == 1)
            failures += not ok
            print(f"{name:<26} exit {done.returncode} ({'ok' if ok else 'WRONG'}) {seconds:6.1f} s "
                  f"{peak:7.0f} MiB  {messages[-1][:90] if messages else ''}")
    return 1 if failures else 0


# The hostile-input classes (issue 26 and before): each test is one case, in its own process.
HOSTILE_TESTS = ("tests/test_hostile.py", "tests/test_cache_hostile.py",
                 "tests/test_batch_hostile.py", "tests/test_mjcf_hostile.py",
                 "tests/test_interrupts.py")


def run_hostile(timeout: float) -> int:
    """Run the hostile-input tests (pytest, JUnit XML) and count per file the
    cases run, handled cleanly (passed) and broken (failed or errored)."""
    import subprocess
    from xml.etree import ElementTree

    with tempfile.TemporaryDirectory() as scratch:
        junit = Path(scratch) / "junit.xml"
        subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                        f"--junitxml={junit}", *HOSTILE_TESTS], cwd=REPO, timeout=timeout,
                       capture_output=True, text=True,
                       env={**__import__("os").environ, "PYTHONPATH": str(REPO)})
        cases = ElementTree.parse(junit).getroot().iter("testcase")
        counts: dict[str, Counter] = {}
        for case in cases:
            outcome = ("broken" if case.find("failure") is not None or case.find("error")
                       is not None else "skipped" if case.find("skipped") is not None
                       else "clean")
            counts.setdefault(case.get("classname", "").rsplit(".", 1)[-1], Counter())[outcome] += 1
    total = Counter()
    for name, count in counts.items():
        total.update(count)
        print(f"{name:<22} {sum(count.values()):4d} run {count['clean']:4d} clean "
              f"{count['broken']:3d} broken {count['skipped']:3d} skipped")
    print(f"{'all':<22} {sum(total.values()):4d} run {total['clean']:4d} clean "
          f"{total['broken']:3d} broken {total['skipped']:3d} skipped")
    return 1 if total["broken"] else 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--count", type=int, default=2000, help="number of mutated models")
    parser.add_argument("--seed", type=int, default=20161)
    parser.add_argument("--models", choices=("sample", "small", "all"), default="all",
                        help="sample models only, with the small shared ones, or all")
    parser.add_argument("--wrapped", action="store_true", help="also compute wrapped muscles")
    parser.add_argument("--equilibrium", action="store_true",
                        help="also solve the fiber-tendon equilibrium of a few muscles")
    parser.add_argument("--save", type=Path, default=None, help="write failing cases here")
    parser.add_argument("--verbose", action="store_true", help="one line per case")
    parser.add_argument("--resources", action="store_true",
                        help="instead: large inputs through the CLI, with time and peak memory")
    parser.add_argument("--memory", type=float, default=2.0, help="address-space limit (GiB) "
                        "for --resources")
    parser.add_argument("--timeout", type=float, default=120.0, help="seconds per --resources case")
    parser.add_argument("--hostile", action="store_true",
                        help="instead: the hostile-input tests, counted per class")
    args = parser.parse_args(argv)
    sys.path.insert(0, str(REPO))
    if args.hostile:
        return run_hostile(timeout=3600)
    if args.resources:
        return run_resources(int(args.memory * 1024 ** 3), args.timeout)
    started = time.perf_counter()
    outcomes, bugs = run(args.count, args.seed, args.models, args.wrapped, args.equilibrium,
                         args.save, verbose=args.verbose)
    seconds = time.perf_counter() - started
    for bug in bugs:
        print(bug)
    print(f"{args.count} mutations in {seconds:.1f} s: {outcomes['valid']} valid, "
          f"{outcomes['user_error']} clean user errors (exit 2), {outcomes['bug']} bugs")
    return 1 if bugs else 0


if __name__ == "__main__":
    sys.exit(main())
