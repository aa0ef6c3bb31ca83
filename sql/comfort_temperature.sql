-- The comfort temperature of the aux term (sql/regressors.sql), for messages that invert it.
SELECT comfort_c() AS comfort_c;
