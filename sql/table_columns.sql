-- The columns of a table or view of the main schema, in order (none when it does not exist): a reader
-- that takes only some of them picks from these.
SELECT column_name FROM information_schema.columns
WHERE table_schema = 'main' AND table_name = $name
ORDER BY ordinal_position;
