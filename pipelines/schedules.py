"""The daily schedule: yesterday for every registered vehicle, in the configured time zone."""

from __future__ import annotations

from datetime import date, datetime, timedelta
from zoneinfo import ZoneInfo

import dagster as dg

from pipelines import settings
from pipelines.partitions import VEHICLE, partition_range_tags

DAILY_CRON = "0 4 * * *"


def daily_run_requests(vehicles: list[str], today: date) -> list[dg.RunRequest]:
    """One run per vehicle over the day before yesterday and yesterday.

    Yesterday is new; the day before is rerun because its last trip may have run past midnight into
    yesterday's telemetry (trips of D read D and D+1). Every write replaces, so the rerun is harmless.
    """
    yesterday = today - timedelta(days=1)
    first = max(yesterday - timedelta(days=1), settings.partitions_start_date())
    return [
        dg.RunRequest(
            run_key=f"daily:{vehicle_id}:{yesterday.isoformat()}",
            tags={**partition_range_tags(vehicle_id, first, yesterday), "ev_energy/trigger": "daily"},
        )
        for vehicle_id in sorted(vehicles)
    ]


def build_daily_schedule(job: dg.UnresolvedAssetJobDefinition) -> dg.ScheduleDefinition:
    timezone = settings.default_timezone()

    @dg.schedule(
        name="daily_vehicle_days",
        cron_schedule=DAILY_CRON,
        execution_timezone=timezone,
        job=job,
        description=f"Every day at 04:00 {timezone}: yesterday's telemetry, trips and segments for every "
        "vehicle (then the models refit what changed, see the models_after_vehicle_days sensor).",
        default_status=dg.DefaultScheduleStatus.RUNNING,
    )
    def daily_vehicle_days(context: dg.ScheduleEvaluationContext) -> list[dg.RunRequest] | dg.SkipReason:
        vehicles = context.instance.get_dynamic_partitions(VEHICLE)
        if not vehicles:
            return dg.SkipReason("no vehicles registered yet (the landing sensor registers them)")
        tick = context.scheduled_execution_time or datetime.now(ZoneInfo(timezone))
        return daily_run_requests(vehicles, tick.astimezone(ZoneInfo(timezone)).date())

    return daily_vehicle_days
