"""tmt_dmc: the Transition Motion Tensor (SIGGRAPH Asia 2021) for dm_control.

Data flows motions -> templates -> tensor -> unified controller -> tasks -> benchmarks.
"""

__version__ = "0.1.0"
