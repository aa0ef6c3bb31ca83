# The ev-energy code location, for `dagster dev -w workspace.yaml` (run from the repository root,
# inside the project's environment: `.venv/bin/dagster dev -w workspace.yaml`).
load_from:
  - python_module:
      module_name: assets.definitions
      attribute: defs
      location_name: ev_energy
