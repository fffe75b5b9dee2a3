"""Wrapped musculotendon lengths against OpenSim 4.6's GeometryPath::getLength.

Inputs come from OpenSim itself (path points in the world, conditional point
activity, wrap surface frames), so this checks only the wrapping layer, not
our kinematics. Poses: uniform in each free coordinate's range, fixed seed.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from conftest import SHARED_MODELS as MODELS
from muscleopt.model.description import PathWrap, Source, Transform, WrapObject
from muscleopt.paths.wrapping import compute_wrapped_path
from muscleopt.paths.wrapping.surfaces import dimensions_from_tags

MODEL_FILES = [
    "opensim-models/arm26.osim",
    "MuscleParamOptimizer-tests/test2_reference.osim",
    "opensim-models/Rajagopal2016.osim",
    "opensim-models/leg6dof9musc.osim",
    "opensim-models/gait10dof18musc.osim",
    "opensim-models/gait2392_thelen2003muscle.osim",
    "opensim-models/Tug_of_War_Millard.osim",
    "MuscleParamOptimizer-tests/gait2392_simbody.osim",
]
N_POSES = 200
SEED = 20240611
TIGHT, LOOSE = 1e-6, 1e-4


def _opensim():
    try:
        import opensim
    except Exception as exc:  # pragma: no cover - depends on the environment
        pytest.skip(f"opensim is not importable: {exc}")
    opensim.Logger.setLevelString("error")
    return opensim


def _np3(v) -> np.ndarray:
    return np.array([v.get(i) for i in range(3)])


def _np33(rotation) -> np.ndarray:
    m = rotation.asMat33()
    return np.array([[m.get(i, j) for j in range(3)] for i in range(3)])


def _wrap_object_from_api(osim, wo, body_name) -> WrapObject:
    """A WrapObject description read from OpenSim's API (the reader's stand-in)."""
    kind = wo.getConcreteClassName()
    dims = {}
    if kind == "WrapCylinder":
        c = osim.WrapCylinder.safeDownCast(wo)
        dims = {"radius": c.get_radius(), "length": c.get_length()}
    elif kind == "WrapSphere":
        dims = {"radius": osim.WrapSphere.safeDownCast(wo).get_radius()}
    elif kind == "WrapEllipsoid":
        dims = {"dimensions": _np3(osim.WrapEllipsoid.safeDownCast(wo).get_dimensions())}
    elif kind == "WrapTorus":
        t = osim.WrapTorus.safeDownCast(wo)
        dims = {"inner_radius": t.get_inner_radius(), "outer_radius": t.get_outer_radius()}
    X = wo.getTransform()
    return WrapObject(wo.getName(), kind, body_name, Transform(_np33(X.R()), _np3(X.p())),
                      bool(wo.get_active()), wo.get_quadrant(), dimensions_from_tags(kind, dims),
                      Source("opensim-api"))


@dataclass
class Sampled:
    names: list            # muscle names
    wraps: dict            # muscle -> [(WrapObject, PathWrap)]
    points: dict           # muscle -> (P, K, 3)
    active: dict           # muscle -> (P, K)
    frames: dict           # muscle -> [(R (P,3,3), t (P,3))]
    length: dict           # muscle -> (P,) OpenSim getLength
    wrap_on: dict          # muscle -> (P, W) OpenSim's current path holds the wrap's points
    description: str       # where the wrap descriptions came from


def sample(path: Path, n_poses: int = N_POSES, seed: int = SEED) -> Sampled:
    osim = _opensim()
    model = osim.Model(str(path))
    state = model.initSystem()
    # Descriptions: the project's reader when it exists and agrees, else OpenSim's API.
    described = None
    try:
        from muscleopt.io.formats.osim import read_osim
        described = read_osim(str(path))
        source = "muscleopt.io.formats.osim.read_osim"
    except Exception:
        source = "OpenSim API"
    bodies = [model.getGround()] + [model.getBodySet().get(i)
                                    for i in range(model.getBodySet().getSize())]
    api_objects, frame_of = {}, {}
    for body in bodies:
        ws = body.getWrapObjectSet()
        for i in range(ws.getSize()):
            wo = ws.get(i)
            api_objects[wo.getName()] = _wrap_object_from_api(osim, wo, body.getName())
            frame_of[wo.getName()] = (body, wo.getTransform())
    muscles = model.getMuscles()
    names, wraps, paths = [], {}, {}
    for m in range(muscles.getSize()):
        mus = muscles.get(m)
        gp = mus.getGeometryPath()
        pws = gp.getWrapSet()
        listed = []
        for j in range(pws.getSize()):
            pw = pws.get(j)
            name = pw.get_wrap_object()
            wo = api_objects[name]
            desc = PathWrap(name, pw.get_method(), (pw.get_range(0), pw.get_range(1)),
                            Source("opensim-api"))
            if described is not None and mus.getName() in described.muscles \
                    and name in described.wrap_objects:
                ours = described.wrap_objects[name]
                ours_pw = described.muscles[mus.getName()].wraps[j]
                assert ours.type == wo.type and ours.quadrant.lower() in (wo.quadrant.lower(), "all")
                assert np.allclose(ours.placement.rotation, wo.placement.rotation, atol=1e-12)
                assert np.allclose(ours.placement.translation, wo.placement.translation)
                assert ours_pw.wrap_object == name and tuple(ours_pw.range) == desc.range
                wo, desc = ours, ours_pw
            else:
                source = "OpenSim API"
            listed.append((wo, desc))
        names.append(mus.getName())
        wraps[mus.getName()] = listed
        pps = gp.getPathPointSet()
        paths[mus.getName()] = (mus, gp, [pps.get(k) for k in range(pps.getSize())])

    coords = model.getCoordinateSet()
    free = [coords.get(i) for i in range(coords.getSize())]
    free = [c for c in free if not c.get_locked() and not c.isDependent(state)]
    rng = np.random.default_rng(seed)
    values = np.array([[rng.uniform(c.getRangeMin(), c.getRangeMax()) for c in free]
                       for _ in range(n_poses)])
    points = {n: np.empty((n_poses, len(paths[n][2]), 3)) for n in names}
    active = {n: np.empty((n_poses, len(paths[n][2])), bool) for n in names}
    frames = {n: [(np.empty((n_poses, 3, 3)), np.empty((n_poses, 3))) for _ in wraps[n]]
              for n in names}
    length = {n: np.empty(n_poses) for n in names}
    wrap_on = {n: np.zeros((n_poses, len(wraps[n])), bool) for n in names}
    for p in range(n_poses):
        for c, v in zip(free, values[p]):
            c.setValue(state, float(v), False)
        model.assemble(state)
        model.realizePosition(state)
        placed = {}
        for name, (body, X_BW) in frame_of.items():
            X = body.getTransformInGround(state)
            R, t = _np33(X.R()), _np3(X.p())
            Rw, tw = _np33(X_BW.R()), _np3(X_BW.p())
            placed[name] = (R @ Rw, R @ tw + t)   # surface frame in ground
        for n in names:
            mus, gp, pts = paths[n]
            for k, pp in enumerate(pts):
                points[n][p, k] = _np3(pp.getLocationInGround(state))
                active[n][p, k] = pp.isActive(state)
            for w, (wo, _) in enumerate(wraps[n]):
                frames[n][w][0][p], frames[n][w][1][p] = placed[wo.name]
            length[n][p] = mus.getLength(state)
            if wraps[n]:
                cur = gp.getCurrentPath(state)
                on = set()
                for i in range(cur.getSize()):
                    wobj = cur.get(i).getWrapObject()
                    if wobj is not None:
                        on.add(wobj.getName())
                wrap_on[n][p] = [wo.name in on for wo, _ in wraps[n]]
    return Sampled(names, wraps, points, active, frames, length, wrap_on, source)


def compare(s: Sampled):
    """Per muscle: (errors (P,), our wrapped flags, details)."""
    out = {}
    for n in s.names:
        res = compute_wrapped_path(s.points[n], s.active[n], s.wraps[n], s.frames[n])
        out[n] = (res.length - s.length[n], res)
    return out


def _straight_clearance(s: Sampled, n: str, p: int) -> str:
    """How far each wrap's surface is from a wrap on/off switch at pose p: the
    least distance of the straight path's segments from the surface centre
    line / centre, relative to its size (about 1 at the switch)."""
    notes = []
    pts = s.points[n][p][s.active[n][p]]
    for w, (wo, _) in enumerate(s.wraps[n]):
        R, t = s.frames[n][w][0][p], s.frames[n][w][1][p]
        local = (pts - t) @ R
        a, b = local[:-1], local[1:]
        if wo.type == "WrapCylinder":
            a, b, size = a[:, :2], b[:, :2], wo.dimensions.radius
        elif wo.type == "WrapEllipsoid":
            size = np.asarray(wo.dimensions.radii)
            a, b, size = a / size, b / size, 1.0
        else:
            size = getattr(wo.dimensions, "radius", getattr(wo.dimensions, "inner_radius", 1.0))
        d = b - a
        tt = np.clip(-np.sum(a * d, axis=1) / np.maximum(np.sum(d * d, axis=1), 1e-30), 0, 1)
        near = np.linalg.norm(a + tt[:, None] * d, axis=1).min() / size
        notes.append(f"{wo.name}: clearance {near:.4f}")
    return "; ".join(notes)


@pytest.fixture(scope="module")
def _opensim_module():
    return _opensim()


@pytest.mark.parametrize("relpath", MODEL_FILES)
def test_lengths_match_opensim(relpath, _opensim_module):
    path = MODELS / relpath
    if not path.exists():
        pytest.skip(f"model {path} is absent (../shared/models not provided)")
    t0 = time.perf_counter()
    s = sample(path)
    t1 = time.perf_counter()
    errors = compare(s)
    t2 = time.perf_counter()
    all_err = np.concatenate([np.abs(e) for e, _ in errors.values()])
    n_wrapped = sum(1 for n in s.names if s.wraps[n])
    bad = [(n, p, e[p]) for n, (e, _) in errors.items() for p in np.flatnonzero(np.abs(e) > TIGHT)]
    print(f"\n{relpath}: {len(s.names)} muscles ({n_wrapped} wrapped), {N_POSES} poses, "
          f"descriptions from {s.description}; max |error| {all_err.max():.3g} m; "
          f"{len(bad)} of {all_err.size} pairs over {TIGHT:g} m "
          f"(OpenSim sampling {t1 - t0:.1f} s, ours {t2 - t1:.2f} s)")
    for n, p, e in bad[:20]:
        ours = errors[n][1].wrapped[p]
        print(f"  {n} pose {p}: error {e:.3g} m, wraps ours {ours.astype(int).tolist()} "
              f"OpenSim {s.wrap_on[n][p].astype(int).tolist()}; {_straight_clearance(s, n, p)}")
    assert np.all(np.isfinite(all_err))
    assert len(bad) <= 0.005 * all_err.size, f"{len(bad)} pairs over {TIGHT} m"
    assert all_err.max() <= LOOSE
    # The wraps present in the path agree wherever the lengths agree.
    for n, (e, res) in errors.items():
        good = np.abs(e) <= TIGHT
        assert np.array_equal(res.wrapped[good], s.wrap_on[n][good]), n
