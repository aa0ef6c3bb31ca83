"""The schedules: yesterday's shard-days every morning, and the freshness check every hour."""

from datetime import date, datetime, timedelta
from zoneinfo import ZoneInfo

import dagster as dg

from assets.jobs import freshness_job, vehicle_days_job
from assets.partitions import VEHICLE, partition_range_tags, vehicle_filter_config
from pipelines import settings
from pipelines.fleet import shards_with_vehicles
from pipelines.landing import rebuild_window

DAILY_CRON = "0 4 * * *"
FRESHNESS_CRON = "15 * * * *"
TIMEZONE = settings.default_timezone()


def daily_run_requests(vehicles: list[str], today: date) -> list[dg.RunRequest]:
    """One run per shard that has vehicles, over yesterday and the day before
    (``pipelines.landing.rebuild_window``), for every vehicle of the shard (an empty filter)."""
    yesterday = today - timedelta(days=1)
    first, last = rebuild_window(yesterday, yesterday)
    return [
        dg.RunRequest(
            run_key=f"daily:{shard}:{yesterday.isoformat()}",
            run_config=vehicle_filter_config([]),
            tags={
                **partition_range_tags(shard, first, last),
                "ev_energy/trigger": "daily",
                "ev_energy/vehicles": str(len(members)),
            },
        )
        for shard, members in shards_with_vehicles(vehicles).items()
    ]


@dg.schedule(
    name="daily_vehicle_days",
    cron_schedule=DAILY_CRON,
    execution_timezone=TIMEZONE,
    job=vehicle_days_job,
    description=f"Every day at 04:00 {TIMEZONE}: yesterday's telemetry, trips and segments, one run per "
    "shard with registered vehicles (then the models refit what changed, see the "
    "models_after_vehicle_days sensor).",
    default_status=dg.DefaultScheduleStatus.RUNNING,
)
def daily_vehicle_days(context: dg.ScheduleEvaluationContext) -> list[dg.RunRequest] | dg.SkipReason:
    """Yesterday for every shard with a registered vehicle, in the configured time zone."""
    vehicles = context.instance.get_dynamic_partitions(VEHICLE)
    if not vehicles:
        return dg.SkipReason("no vehicles registered yet (the landing sensor registers them)")
    tick = context.scheduled_execution_time or datetime.now(ZoneInfo(TIMEZONE))
    return daily_run_requests(vehicles, tick.astimezone(ZoneInfo(TIMEZONE)).date())


hourly_vehicle_freshness = dg.ScheduleDefinition(
    name="hourly_vehicle_freshness",
    job=freshness_job,
    cron_schedule=FRESHNESS_CRON,
    default_status=dg.DefaultScheduleStatus.RUNNING,
    description="Every hour: flag vehicles that stopped uploading.",
)
