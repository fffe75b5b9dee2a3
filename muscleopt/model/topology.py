"""The tree of a model's bodies: which joints lie between bodies."""
from __future__ import annotations

from muscleopt.model.description import Model


def ancestors(model: Model, body: str) -> list[str]:
    chain = [body]
    while chain[-1] != model.ground:
        joint = model.joint_of_body(chain[-1])
        if joint is None:
            break
        chain.append(joint.parent.body)
    return chain


def joints_between(model: Model, bodies) -> list[str]:
    """Joints on the tree paths joining ``bodies`` (in the given order) through
    their lowest common ancestor."""
    chains = {body: ancestors(model, body) for body in dict.fromkeys(bodies)}
    common = set.intersection(*(set(chain) for chain in chains.values()))
    joints: list[str] = []
    for chain in chains.values():
        for body in chain:
            if body in common:
                break
            joint = model.joint_of_body(body)
            if joint is not None and joint.name not in joints:
                joints.append(joint.name)
    return joints
