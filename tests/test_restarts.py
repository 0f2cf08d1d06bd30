"""The supervisor's restart schedule: a back-off that doubles while a child keeps dying, and a
crash loop reported, not hidden."""

from shapegrasp.cluster.supervisor import (
    CRASH_LOOP_EXITS,
    FIRST_BACKOFF_S,
    MAX_BACKOFF_S,
    STEADY_AFTER_S,
    Restarts,
)


def test_a_child_that_keeps_dying_waits_twice_as_long_each_time_up_to_the_cap():
    record, now, waits = Restarts(), 0.0, []
    for _ in range(8):
        record.died(-9, now, ran_s=2.0)
        waits.append(record.backoff_s)
        now = record.due + 2.0
    assert waits == [1.0, 2.0, 4.0, 8.0, 16.0, MAX_BACKOFF_S, MAX_BACKOFF_S, MAX_BACKOFF_S]
    assert record.last_exit_code == -9


def test_a_child_that_ran_for_a_minute_is_restarted_after_the_first_back_off_again():
    record = Restarts()
    for now in (0.0, 5.0, 15.0):
        record.died(1, now, ran_s=3.0)
    assert record.backoff_s == 4.0
    record.died(1, 100.0, ran_s=STEADY_AFTER_S)
    assert (record.backoff_s, record.due) == (FIRST_BACKOFF_S, 100.0 + FIRST_BACKOFF_S)


def test_five_deaths_within_a_minute_are_a_crash_loop_and_older_ones_fall_out():
    record = Restarts()
    for now in range(CRASH_LOOP_EXITS - 1):
        record.died(1, float(now), ran_s=0.5)
    assert not record.crash_loop
    record.died(1, 10.0, ran_s=0.5)
    assert record.crash_loop
    record.died(1, 10.0 + STEADY_AFTER_S + 5.0, ran_s=0.5)
    assert not record.crash_loop and len(record.exits) == 1
