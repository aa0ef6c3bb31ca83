"""The Dagster layer of ev-energy: every module that imports ``dagster`` lives here.

landing (``raw_dumps``) → ``telemetry_1hz`` → ``trips`` → ``segments`` → ``screening`` → ``fits``
→ ``coefficients`` / ``predictions`` → ``report``.

One module per kind of Dagster object (``partitions``, ``resources``, ``jobs``, ``schedules``,
``sensors``, ``execution``), one per stage of assets (``landing``, ``telemetry``, ``trips``, ``models``),
``definitions`` gathering them and ``runner`` executing them for ``ev-energy run``. Assets stay thin:
they resolve partitions and resources, call the stage's entry in ``pipelines/<stage>/stage.py`` and map
its plain result to ``MaterializeResult`` / ``AssetCheckResult``.
"""
