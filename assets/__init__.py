"""The Dagster assets of ev-energy, one module per stage of the flow.

landing (``raw_dumps``) → ``telemetry_1hz`` → ``trips`` → ``segments`` → ``screening`` → ``fits``
→ ``coefficients`` / ``predictions`` → ``report``.

Assets stay thin: they resolve partitions and resources, call the domain functions in
``pipelines``, and report metadata. Only ``pipelines.definitions`` imports this package.
"""
