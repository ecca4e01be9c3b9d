"""Template controllers: one PPO-trained, phase-indexed controller per motion."""

from tmt_dmc.templates.controller import PhaseClock, TemplateController, load

__all__ = ["PhaseClock", "TemplateController", "load"]
