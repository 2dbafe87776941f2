"""
What a recording lost: counted while recording, kept in the MCAP file, read back.

A recorder counts per topic the messages that DDS dropped before they reached it: the QoS
message-lost event, where the middleware gives it, and the samples missing between the
publication sequence numbers of a topic's one writer (:class:`SequenceGaps`; Fast DDS does
not always raise the event for a reliable reader whose writer's history overflowed). Where
the middleware gives no sequence number, or a topic has several writers, the joint states'
header stamps at their fixed period tell instead (:class:`StampGaps`), less exactly: a
publisher that skips a period (a wall-clock timer behind its rate) shows a gap there that DDS
never dropped. At close the counts go into the file as the metadata record
:data:`LOSS_METADATA` (topic -> count, zero where nothing was lost); :func:`read_losses`
gives them back.
"""

from typing import Callable, Optional

LOSS_METADATA = 'crane_adaptive/lost_messages'  # MCAP metadata record: topic -> count
CALIBRATION_GAPS = 20  # stamp differences whose median is taken as the period


class SequenceGaps:
    """
    Count the samples missing between the publication sequence numbers of a topic's writer.

    A DDS writer numbers its samples 1, 2, 3, ...; a reader that gets n + k after n missed
    k - 1 of them, exactly, whatever the writer's rate or timing. The numbers are per writer
    and the message info does not say which writer sent a sample, so a jump is counted only
    while the topic has one publisher (``publishers()``, asked at a jump only): with several
    the numbers interleave and the count stops (:attr:`usable` False) for the stamps to
    take over. A number not above the last (another writer, a writer started again) counts
    nothing; neither do samples before the first received (sent before the reader had met
    the writer: not meant for it). None (a middleware that gives no numbers) makes it
    unusable too.
    """

    def __init__(self, publishers: Callable[[], int]) -> None:
        self.missing = 0
        self.usable = True
        self._publishers = publishers
        self._last: Optional[int] = None

    def add(self, sequence: Optional[int]) -> int:
        """Take the next sample's publication sequence number; return how many newly missing."""
        if not self.usable:
            return 0
        if not sequence:
            self.usable = False
            return 0
        last, self._last = self._last, sequence
        if last is None or sequence <= last + 1:
            return 0
        if self._publishers() != 1:
            self.usable = False
            return 0
        missing = sequence - last - 1
        self.missing += missing
        return missing


class StampGaps:
    """
    Count the samples missing from a stream stamped every period, from the stamps alone.

    The period is first the median of the first CALIBRATION_GAPS differences between
    successive stamps, then the mean over every period since the first stamp (a lockstep
    plant's stamps are exact; a wall-clock plant's jitter by its timer's latency, which the
    mean evens out). A difference of about k periods (more than 1.5) means k - 1 samples
    missing; a stamp repeated (a lockstep step published again) or older than the last one
    counts nothing. A plant that publishes no sample for a while on purpose (a simulated
    sensor dropout) shows as missing samples too.
    """

    def __init__(self) -> None:
        self.missing = 0
        self.period = None  # ns, once calibrated
        self._first = None
        self._last = None
        self._periods = 0  # periods from the first stamp to the last
        self._differences: list = []

    def add(self, stamp: int) -> int:
        """Take the next sample's stamp (ns); return how many samples are newly missing."""
        last = self._last
        if last is not None and stamp <= last:
            return 0
        self._last = stamp
        if last is None:
            self._first = stamp
            return 0
        if self.period is None:
            self._differences.append(stamp - last)
            if len(self._differences) < CALIBRATION_GAPS:
                return 0
            self.period = sorted(self._differences)[len(self._differences) // 2]
            differences, self._differences = self._differences, []
        else:
            differences = [stamp - last]
        missing = 0
        for difference in differences:
            periods = max(1, round(difference / self.period)) \
                if 2 * difference > 3 * self.period else 1
            missing += periods - 1
            self._periods += periods
        self.period = (stamp - self._first) / self._periods
        self.missing += missing
        return missing


def loss_record(lost: dict) -> dict:
    """Return the metadata record's data of ``lost`` (topic -> count): strings, as MCAP wants."""
    return {topic: str(int(count)) for topic, count in lost.items()}


def describe_losses(lost: dict | None) -> str:
    """Return 'topic count, ...' of the topics that lost messages, 'nothing', or 'not known'."""
    if lost is None:
        return 'not known (the recording does not say)'
    return ', '.join(f'{topic} {count}' for topic, count in lost.items() if count) or 'nothing'


def read_losses(reader) -> dict | None:
    """
    Return the loss counts (topic -> int) of an MCAP file open in ``reader`` (mcap's).

    None when the file has no loss record (a file written by another recorder, or before the
    counts were kept).
    """
    for record in reader.iter_metadata():
        if record.name == LOSS_METADATA:
            return {topic: int(count) for topic, count in record.metadata.items()}
    return None
