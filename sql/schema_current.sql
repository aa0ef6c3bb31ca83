-- Whether the database already holds the schema of sql/schema/*.sql: ensure_schema recorded its
-- digest ($digest) in warehouse_info, and every table it creates ($tables) is still there.
-- Run only once warehouse_info exists. Parameters: $digest, $tables (VARCHAR[]).
SELECT (SELECT value FROM warehouse_info WHERE key = 'schema_digest') IS NOT DISTINCT FROM $digest
   AND (SELECT count(*) FROM information_schema.tables
        WHERE table_schema = 'main' AND list_contains($tables, table_name)) = len($tables);
