"""ev-energy: EV CAN logger dumps to energy-consumption models (De Cauwer et al., Energies 2015).

``pipelines`` is the library: pure domain code (decode, resample, trips SQL, fits, report) with one
``stage.py`` per stage that the Dagster layer in ``assets`` calls. No module here imports ``dagster``
or ``assets``, except the command line's ``run``, which starts ``assets.runner`` late.
"""

__version__ = "0.1.0"
