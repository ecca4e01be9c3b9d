"""Template controllers: one PPO-trained, phase-indexed controller per motion."""

from tmt_dmc.templates.controller import (
  PhaseClock,
  TemplateController,
  load,
  load_all,
  path_for,
  vocabulary_from_flag,
)

__all__ = [
  "PhaseClock",
  "TemplateController",
  "load",
  "load_all",
  "path_for",
  "vocabulary_from_flag",
]
