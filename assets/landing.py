"""The landing zone as a source asset: raw logger uploads that the pipeline reads and never writes."""

import dagster as dg

from pipelines.partitions import vehicle_day_partitions

raw_dumps = dg.AssetSpec(
    key="raw_dumps",
    group_name="landing",
    partitions_def=vehicle_day_partitions,
    description=(
        "Raw uploads of the vehicles' loggers under `LANDING/<vehicle_id>/`: candump -L CAN logs "
        "(plain or gzip) with NMEA side files, Vector ASC/BLF, PEAK TRC, ASAM MF4, Leaf Spy Pro CSV "
        "or TUM i3 trip files, with an optional `vehicle.toml`. Read-only: the pipeline never modifies them."
    ),
    kinds={"file"},
)
