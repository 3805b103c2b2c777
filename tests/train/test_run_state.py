"""The training run's mutable state: position bookkeeping and the throughput window."""

import math

from cuvo.train.run_state import ThroughputWindow, TrainPosition


def test_position_closes_the_epoch_after_its_last_batch_and_round_trips_through_a_checkpoint():
    position = TrainPosition()
    ends = []
    for _ in range(7):
        position.count_step()
        ends.append(position.close_epoch(3))
    assert ends == [False, False, True, False, False, True, False]
    assert (position.step, position.epoch, position.batch_in_epoch) == (7, 2, 1)
    position.counters["bad_steps"] = 2
    restored = TrainPosition.from_state({"step": position.step, **position.state()})
    assert restored == position
    assert restored.counters is not position.counters  # the checkpoint holds a copy


def test_window_rates_and_mean_loss_leave_out_skipped_steps():
    window = ThroughputWindow()
    window.add(16, 2.0, 0.5, 1.5)
    window.add(16, 2.0, 0.0, float("nan"))  # a skipped step: counted in time and samples, not in the loss
    window.add(16, 4.0, 1.5, 0.5)
    assert window.samples_per_s == 48 / 8.0
    assert window.wait_fraction == 2.0 / 8.0
    assert window.mean_loss == 1.0
    empty = ThroughputWindow()
    assert empty.samples_per_s == 0.0 and empty.mean_loss == 0.0 and math.isfinite(empty.wait_fraction)
