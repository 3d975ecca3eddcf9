"""One landing, on the physics path the config's ``[physics] model`` names: ``"callbacks"`` (the
paper's laws applied at every step, compiled or in Python: rlv_mujoco.callback_model) or
``"native"`` (stock MuJoCo alone: rlv_mujoco.native_model). Both land the same :class:`LandingResult`
(rlv_mujoco.landing_result); :func:`compare_paths` lands a condition on both.

This module is above both paths and only picks one; neither imports it. It also keeps the names
that lived here before the physics was split (2026-12-21), importable as ``rlv_mujoco.landing.X``:

- the result, the verdict and the run's length: rlv_mujoco.landing_result;
- the ground frame, the initial state, the hull's clearance: rlv_mujoco.touchdown;
- the callback path: rlv_mujoco.callback_model (its laws: callback_laws, compiled_laws).

Deprecated for one release (they warn): ``simulate(native=...)`` is ``simulate(compiled=...)`` and
``load_native_laws`` is :func:`load_compiled_laws` ("native" is the stock-MuJoCo path's word; the
callbacks of native/laws.c are "compiled").
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

from .callback_model import simulate_callbacks
from .compiled_laws import MAX_LEGS, load_compiled_laws
from .config import Config, as_config, with_overrides
from .landing_result import (
    ENERGY_ERROR_LIMIT, EXTENSION_CHUNK, EXTENSION_LIMIT, MAX_STEPS, OUTCOMES, SETTLE_ENERGY_FRACTION,
    SETTLE_WINDOW, TOPPLE_SAMPLE, Judge, LandingResult, RecordedLanding, Trajectory, body_axis, build_result,
    landing_outcome, run_length, run_limit, tilt_deg,
)
from .native_mapping import NativeMapping, native_mapping
from .native_model import NATIVE_TIMESTEP, simulate_native
from .responses import response_keys
from .touchdown import BODY_POINTS, RIM_BLEND, GroundFrame, initial_state, lock_hinge_angle, rim_clearance
from .vehicle import TIMESTEP

__all__ = [
    "simulate", "compare_paths", "Comparison", "COMPARED", "load_compiled_laws", "LandingResult", "Trajectory",
    "RecordedLanding", "build_result", "Judge", "OUTCOMES", "landing_outcome", "run_limit", "run_length",
    "body_axis", "tilt_deg", "GroundFrame", "initial_state", "lock_hinge_angle", "rim_clearance",
    "ENERGY_ERROR_LIMIT", "EXTENSION_CHUNK", "EXTENSION_LIMIT", "MAX_STEPS", "SETTLE_ENERGY_FRACTION",
    "SETTLE_WINDOW", "TOPPLE_SAMPLE", "BODY_POINTS", "RIM_BLEND", "MAX_LEGS", "RESPONSE_KEYS",
    "load_native_laws", "NATIVE_TIMESTEP", "TIMESTEP",
]

RESPONSE_KEYS = response_keys()  # the registry's order when imported (LandingResult.to_dict reads it live)


def simulate(
    cfg: Config,
    condition: str,
    *,
    timestep: float | None = None,
    duration: float | None = None,
    record: bool = True,
    compiled: bool = True,
    extend: bool = True,
    native: bool | None = None,
) -> LandingResult:
    """Simulate one landing of ``cfg`` in the named condition and report its responses.

    The landing runs ``duration`` (default: the condition's), then, with ``extend``, goes on until
    it has settled or tipped, at most to EXTENSION_LIMIT seconds (or MAX_STEPS steps);
    ``outcome`` says which. ``extend=False`` runs exactly ``duration`` and judges that run
    (tipped or settled by its end, else unsettled). ``timestep`` (default: the path's own, TIMESTEP =
    2e-4 s for the callbacks, NATIVE_TIMESTEP = 4e-4 s for the native model) and ``duration`` are
    seconds, finite and > 0, the duration at least one step
    and at most :data:`MAX_STEPS`: else a ValueError (a TypeError for a non-number), or a
    ConfigError naming the condition's duration when that is the cause. ``compiled=False`` runs the
    force laws as Python callbacks (the reference the compiled ones are tested against) instead of
    the compiled ones (``native=`` is its deprecated name). With ``[physics] model = "native"`` the
    landing runs in stock MuJoCo instead (:func:`rlv_mujoco.native_model.simulate_native`; ``compiled``
    does not apply). ``cfg`` may be the path of a config (loaded); anything else but a Config is a
    TypeError.
    """
    if native is not None:
        warnings.warn("simulate(native=...) is deprecated: use compiled=... (native now names the "
                      "stock-MuJoCo path, [physics] model = \"native\")", DeprecationWarning, stacklevel=2)
        compiled = native
    cfg = as_config(cfg)
    if cfg.physics.model == "native":
        return simulate_native(cfg, condition, timestep=NATIVE_TIMESTEP if timestep is None else timestep,
                               duration=duration, record=record, extend=extend)
    return simulate_callbacks(cfg, condition, timestep=TIMESTEP if timestep is None else timestep,
                              duration=duration, record=record, compiled=compiled, extend=extend)


def load_native_laws() -> None:
    """Deprecated name of :func:`load_compiled_laws` (kept one release)."""
    warnings.warn("rlv_mujoco.landing.load_native_laws is deprecated: use load_compiled_laws",
                  DeprecationWarning, stacklevel=2)
    load_compiled_laws()


# --- both paths side by side ------------------------------------------------------------------------

COMPARED = ("a_max", "f_max", "s_max", "c_min", "tilt_max_deg")


@dataclass(frozen=True)
class Comparison:
    """One condition landed by the callback path (the paper's laws) and by the native model."""

    condition: str
    callbacks: LandingResult
    native: LandingResult
    mapping: NativeMapping

    def differences(self) -> dict[str, float | None]:
        """Relative difference native / callbacks - 1 of each response (None where it is 0)."""
        out: dict[str, float | None] = {}
        for key in COMPARED:
            reference = getattr(self.callbacks, key)
            out[key] = getattr(self.native, key) / reference - 1.0 if reference else None
        return out

    def to_dict(self) -> dict:
        return {"condition": self.condition, "callbacks": self.callbacks.to_dict(),
                "native": self.native.to_dict(), "difference": self.differences(),
                "native_notes": list(self.native.notes), "mapping": self.mapping.to_dict()}


def compare_paths(cfg: Config, condition: str, *, timestep: float = TIMESTEP, record: bool = True) -> Comparison:
    """Land ``condition`` with both physics models (whatever ``cfg``'s [physics] model says), both
    at ``timestep`` (the callback path's default, not the native model's own NATIVE_TIMESTEP), so
    that the differences are the models'."""
    callbacks = simulate(with_overrides(cfg, {"physics.model": "callbacks"}), condition, timestep=timestep, record=record)
    native_cfg = with_overrides(cfg, {"physics.model": "native"})
    native = simulate(native_cfg, condition, timestep=timestep, record=record)
    return Comparison(condition=condition, callbacks=callbacks, native=native,
                      mapping=native_mapping(native_cfg, native_cfg.condition(condition)))
