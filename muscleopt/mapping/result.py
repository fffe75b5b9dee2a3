"""What a mapping returns: one MuscleResult per reference muscle (values,
method, diagnostics, warnings) in a ScaleResult, which also gives the
parameters to write, the optimized description, the file bytes and the
report. Force scaling (muscleopt.mapping.force) attaches its own result.

Units: metres, radians, newtons.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

from muscleopt.mapping.fit import LinearFit
from muscleopt.mapping.settings import ScaleSettings
from muscleopt.model.description import Model

if TYPE_CHECKING:
    from muscleopt.mapping.force import ForceScaling

OPTIMIZED, SKIPPED = "optimized", "skipped"


@dataclass(frozen=True)
class MuscleResult:
    """One reference muscle's outcome: its values, method, diagnostics and warnings."""

    muscle: str
    type: str
    status: str  # optimized | skipped
    reason: str  # why skipped, or why a fallback method was used
    coordinates: tuple[str, ...] = ()
    sampling: str = ""  # the pose design: grid | sobol
    poses_sampled: int = 0
    poses_used: int = 0
    reference_optimal_fiber_length: float = math.nan
    reference_tendon_slack_length: float = math.nan
    target_optimal_fiber_length_before: float = math.nan
    target_tendon_slack_length_before: float = math.nan
    fit: LinearFit | None = None  # also kept for a muscle skipped for want of a positive solution
    warnings: tuple[str, ...] = ()
    # The fit's outcome as assess measures it: RMSE of the target's own
    # normalized fiber length (its equilibrium at the new values) against the
    # reference's, over the used poses where the target has an equilibrium
    # (NaN for a compliant target of the reference's own type: see _fit_muscle).
    fiber_rmse: float = math.nan
    split: str = ""  # how the target's length was split: reference (eq. 6) | target
    target_name: str = ""  # the target's muscle, when a muscle map names another

    @property
    def target_muscle(self) -> str:
        return self.target_name or self.muscle

    @property
    def is_optimized(self) -> bool:
        return self.status == OPTIMIZED

    @property
    def method(self) -> str:
        return self.fit.method if self.fit else ""

    @property
    def optimal_fiber_length(self) -> float:
        """The new value; the target's own for a skipped muscle."""
        if self.status == OPTIMIZED:
            return self.fit.optimal_fiber_length
        return self.target_optimal_fiber_length_before

    @property
    def tendon_slack_length(self) -> float:
        if self.status == OPTIMIZED:
            return self.fit.tendon_slack_length
        return self.target_tendon_slack_length_before


@dataclass(frozen=True)
class ScaleResult:
    """A scaling's outcome: one MuscleResult a reference muscle, the models and settings."""

    reference: Model
    target: Model
    settings: ScaleSettings
    muscles: tuple[MuscleResult, ...]
    seconds: float
    poses_evaluated: int
    forces: ForceScaling | None = None  # muscleopt.mapping.force.scale_forces attaches it

    @property
    def optimized(self) -> tuple[MuscleResult, ...]:
        return tuple(m for m in self.muscles if m.status == OPTIMIZED)

    def _new_forces(self) -> dict[str, float]:
        """max_isometric_force of each optimized muscle, when force scaling ran."""
        if self.forces is None or not self.forces.settings.enabled:
            return {}
        return {m.muscle: m.max_isometric_force for m in self.forces.scaled}

    def parameters(self) -> dict[str, dict[str, float]]:
        forces = self._new_forces()
        values = {m.target_muscle: {"optimal_fiber_length": m.optimal_fiber_length,
                                    "tendon_slack_length": m.tendon_slack_length}
                  for m in self.optimized}
        target_of = {m.muscle: m.target_muscle for m in self.muscles}
        for name, force in forces.items():
            values[target_of[name]]["max_isometric_force"] = force
        return values

    def report(self):
        from muscleopt.mapping.report import report_frame
        return report_frame(self)

    def optimized_model(self) -> Model:
        """The target description with the new values (for further computation)."""
        muscles = dict(self.target.muscles)
        for name, values in self.parameters().items():
            muscles[name] = replace(muscles[name], **values)
        return replace(self.target, muscles=muscles)

    def model_bytes(self) -> bytes:
        """The target file with only the two values of each optimized muscle
        changed (three, with max_isometric_force, after force scaling)."""
        from muscleopt.io.writers import write_parameters
        return write_parameters(self.target, self.parameters())

    def model_files(self, output) -> list:
        """(path, bytes) of each file of the optimized model written as
        ``output``: that file, and for an MJCF target whose muscles live in
        included files, the edited copies of those files
        (muscleopt.io.writers.write_parameter_files)."""
        from muscleopt.io.writers import write_parameter_files
        return write_parameter_files(self.target, self.parameters(), output)
