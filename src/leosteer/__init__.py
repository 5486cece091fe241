"""leosteer: plan, simulate and drive the steering of az-el antenna rotators for LEO satellites.

Data flow: elements -> lookangles -> passes -> strategies -> simulate -> metrics -> plots/drivers.
"""

__version__ = "0.1.0"
