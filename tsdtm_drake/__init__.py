"""tsdtm-drake: parametric Triple-Scissor Deployable Truss Mechanism in Drake.

Data flows geometry -> sdf -> plant -> analyses; see README.md.
"""

__version__ = "0.1.0"
