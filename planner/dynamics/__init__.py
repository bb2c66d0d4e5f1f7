"""Dynamics of CENTAUROB (Ch. 6): virtual work over all 27 bodies, phases, friction."""

from planner.dynamics.friction import friction_force
from planner.dynamics.generalized import GeneralizedForces
from planner.dynamics.inverse import DoubleSupportSystem, InverseDynamics, SingleSupport

__all__ = ["GeneralizedForces", "InverseDynamics", "SingleSupport", "DoubleSupportSystem", "friction_force"]
