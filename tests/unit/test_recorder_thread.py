"""device.recorder.RecorderThread: the recorder's encoding and writing off the daemon's thread,
frames and events in order, nothing lost on close, a write error raised to the caller."""

from __future__ import annotations

import errno
import io

import numpy as np
import pytest

from device.recorder import RecorderThread, ResultsRecorder
from device.work import FrameWork
from hal.errors import RecordingError
from hal.recording import SessionReader, SessionWriter
from hal.types import Frame, ImuSample

T0 = 5_000_000_000


def _work(k: int) -> FrameWork:
    t = T0 + k * 100_000_000
    imu = tuple(ImuSample((0.0, 0.0, 0.1), (0.0, 0.0, 9.81), t - j * 5_000_000) for j in (2, 1))
    return FrameWork(Frame(np.full((48, 64), k, np.uint8), k, t), imu)


class _FailingFile(io.FileIO):
    """A real file whose writes fail after ``budget`` bytes (a full disk)."""

    def __init__(self, path, budget: int) -> None:
        super().__init__(path, "wb")
        self.budget = budget

    def write(self, data) -> int:
        if self.budget <= 0:
            raise OSError(errno.ENOSPC, "injected ENOSPC")
        n = super().write(memoryview(data)[: self.budget])
        self.budget -= n
        return n


def test_everything_queued_is_written_in_order(tmp_path):
    path = tmp_path / "s.mcap"
    host = [T0]
    with SessionWriter(path, flush_interval=0.0) as writer:
        recorder = RecorderThread(ResultsRecorder(writer, clock=lambda: host[0]), queue_size=1)
        for k in range(30):
            host[0] = T0 + k * 100_000_000 + 1_000  # the loop's clock 1 us after the frame
            recorder(_work(k))
            if k % 10 == 9:
                recorder.write_event({"type": "speech", "t_ns": host[0], "state": "started"})
        recorder.close()
        recorder.close()  # twice: nothing more
        assert recorder.cpu_s > 0
        with pytest.raises(RuntimeError, match="already closed"):
            recorder(_work(30))
    with SessionReader(path) as reader:
        messages = list(reader.messages(decode=False))
    frames = [m.sequence for m in messages if m.topic == "/camera/image/compressed"]
    assert frames == list(range(30))
    assert sum(m.topic == "/imu/data_raw" for m in messages) == 60
    speech = [m.log_time for m in messages if m.topic == "/pipeline/speech"]
    # each on the offset of the frame queued before it: the event's own time on the stream
    assert speech == [T0 + k * 100_000_000 for k in (9, 19, 29)]


def test_a_write_error_reaches_the_caller(tmp_path):
    path = tmp_path / "s.mcap"
    writer = SessionWriter(path, flush_interval=0.0, opener=lambda p: _FailingFile(p, 20_000))
    recorder = RecorderThread(ResultsRecorder(writer), queue_size=2)
    raised = None
    for k in range(100):
        try:
            recorder(_work(k))
        except RecordingError as exc:
            raised = exc
            break
    if raised is None:  # the writer failed after the last call: close says it
        with pytest.raises(RecordingError) as info:
            recorder.close()
        raised = info.value
    else:
        with pytest.raises(RecordingError):  # stays failed
            recorder.write_event({"type": "speech", "t_ns": T0, "state": "started"})
        recorder.close()  # raised already: not again
    assert raised.errno == errno.ENOSPC
    writer.close()


def test_queue_size_is_checked():
    with SessionWriter(None) as writer, pytest.raises(ValueError, match="queue_size"):
        RecorderThread(ResultsRecorder(writer), queue_size=0)
