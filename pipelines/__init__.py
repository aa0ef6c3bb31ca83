"""ev-energy: EV CAN logger dumps to energy-consumption models (De Cauwer et al., Energies 2015).

Import rule: modules in ``pipelines`` never import ``assets``; only ``pipelines.definitions``
(and the CLI, through it) does. ``assets`` modules import the domain code from ``pipelines``.
"""

__version__ = "0.1.0"
