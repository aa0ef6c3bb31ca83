-- Whether a table of the main schema exists (the model stage reads last run's outputs if so).
SELECT count(*) > 0 FROM information_schema.tables WHERE table_schema = 'main' AND table_name = $name;
