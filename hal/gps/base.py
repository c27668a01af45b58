"""Base class of GPS backends."""

from __future__ import annotations

from hal.device import Device
from hal.types import GpsFix


class Gps(Device[GpsFix]):
    """A source of :class:`hal.types.GpsFix`, one per epoch.

    Attributes
    ----------
    bad_sentences
        Sentences skipped so far (checksum, truncation, binary noise).
    """

    bad_sentences: int = 0

    @property
    def sentences(self) -> int | None:
        """Well-formed sentences read so far, or None when the backend does not decode NMEA
        itself (sessions, the simulator). Backends that decode keep their
        :class:`hal.gps.nmea.NmeaDecoder` in ``_decoder``."""
        decoder = getattr(self, "_decoder", None)
        return None if decoder is None else decoder.sentences
