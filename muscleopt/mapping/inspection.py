"""A model's muscles and coordinates as plain data, and as text."""
from __future__ import annotations

from muscleopt.mapping.coordinates import candidate_coordinates
from muscleopt.model.topology import joints_between
from muscleopt.model.description import Model


def describe(model: Model) -> dict:
    coupled = {c.dependent: c for c in model.couplers}
    coordinates = []
    for name, c in model.coordinates.items():
        coordinates.append({
            "name": name, "joint": c.joint, "motion_type": c.motion_type,
            "range": list(c.range), "default_value": c.default_value, "locked": c.locked,
            "clamped": c.clamped,
            "coupled_to": coupled[name].independents[0] if name in coupled else None,
        })
    muscles = []
    for name, m in model.muscles.items():
        bodies = []
        for point in m.path:
            if point.frame.body not in bodies:
                bodies.append(point.frame.body)
        candidates, _ = candidate_coordinates(model, m)
        muscles.append({
            "name": name, "type": m.type,
            "max_isometric_force": m.max_isometric_force,
            "optimal_fiber_length": m.optimal_fiber_length,
            "tendon_slack_length": m.tendon_slack_length,
            "pennation_angle_at_optimal": m.pennation_angle_at_optimal,
            "max_contraction_velocity": m.max_contraction_velocity,
            "bodies": bodies,
            "joints_crossed": joints_between(model, [*reversed(bodies), *(
                model.wrap_objects[w.wrap_object].body for w in m.wraps)]),
            "coordinates": candidates,
            "path_points": [{"name": p.name, "kind": p.kind, "body": p.frame.body} for p in m.path],
            "wrap_objects": [{"name": w.wrap_object, "type": model.wrap_objects[w.wrap_object].type,
                              "body": model.wrap_objects[w.wrap_object].body, "method": w.method,
                              "range": list(w.range)} for w in m.wraps],
        })
    return {"model": model.name, "file": model.file, "format": model.format,
            "version": model.version, "bodies": list(model.bodies),
            "coordinates": coordinates, "muscles": muscles,
            "unsupported": list(model.unsupported)}


def describe_text(description: dict) -> str:
    lines = [f"{description['model']} ({description['file']}, {description['format']} "
             f"version {description['version']}): {len(description['bodies'])} bodies, "
             f"{len(description['coordinates'])} coordinates, {len(description['muscles'])} muscles",
             "", "Coordinates:",
             f"  {'name':<24} {'joint':<20} {'range':<22} {'default':>9}  state"]
    for c in description["coordinates"]:
        state = [s for s, on in (("locked", c["locked"]), ("clamped", c["clamped"])) if on]
        if c["coupled_to"]:
            state.append(f"coupled to {c['coupled_to']}")
        lines.append(f"  {c['name']:<24} {c['joint']:<20} "
                     f"[{c['range'][0]:>8.4f}, {c['range'][1]:>8.4f}] {c['default_value']:>9.4f}  "
                     f"{', '.join(state)}")
    lines += ["", "Muscles:",
              f"  {'name':<18} {'type':<30} {'F_iso [N]':>9} {'l_o [m]':>8} {'l_s [m]':>8} "
              f"{'alpha_o':>7}  bodies / wrap objects"]
    for m in description["muscles"]:
        wraps = ", ".join(f"{w['name']} ({w['type']})" for w in m["wrap_objects"])
        lines.append(f"  {m['name']:<18} {m['type']:<30} {m['max_isometric_force']:>9.1f} "
                     f"{m['optimal_fiber_length']:>8.4f} {m['tendon_slack_length']:>8.4f} "
                     f"{m['pennation_angle_at_optimal']:>7.4f}  {' > '.join(m['bodies'])}"
                     + (f"; wraps: {wraps}" if wraps else ""))
    if description["unsupported"]:
        lines += ["", "Not computed:"] + [f"  {u}" for u in description["unsupported"]]
    return "\n".join(lines)
