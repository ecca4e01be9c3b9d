"""Characters: each walker as one `Character` value, registered by name.

`get("quadruped")` is the Go1-class dog. A user's walker is a `Character` passed to
`register`; see `tmt_dmc/characters/character.py` for its fields.
"""

from tmt_dmc.characters.character import DEFAULT, Character, check_same, get, names, register
from tmt_dmc.characters.legs import ThreeJointLegs
from tmt_dmc.characters.quadruped import QUADRUPED

__all__ = [
  "DEFAULT",
  "QUADRUPED",
  "Character",
  "ThreeJointLegs",
  "check_same",
  "get",
  "names",
  "register",
]

from tmt_dmc.characters.biped import BIPED  # noqa: E402, F401 - the second character, after the first
