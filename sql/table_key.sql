-- The primary key columns of a table of the main schema, in key order (none: an empty list). Readers
-- sort by them so a table reads in the same order however its rows were written.
SELECT coalesce(any_value(constraint_column_names), [])
FROM duckdb_constraints()
WHERE schema_name = 'main' AND table_name = $name AND constraint_type = 'PRIMARY KEY';
