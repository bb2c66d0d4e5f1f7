"""The platform names, in the order of every 18-, 21- and 54-vector of the planner.

A leaf module without imports: request validation and the independent Pinocchio model read
it without loading CasADi.
"""

__all__ = ["PLATFORMS"]

#: Platform names in the order of every 18- and 21-vector.
PLATFORMS: tuple[str, str, str] = ("hip", "foot1", "foot2")
