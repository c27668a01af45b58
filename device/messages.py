"""What the helmet says: every spoken text in one table, per language.

A message is a key and its fields; :func:`text` fills the template of ``[speech] language``
(a missing language or key falls back to English, so a partial translation still speaks). To
add a language: copy the ``"en"`` table under its code (``"fr"``), translate the right-hand
sides keeping the ``{fields}``, and set ``[speech] language`` and ``voice`` (espeak-ng's voice
of that language). ``omnihelm say --catalogue`` prints the table.
"""

from __future__ import annotations

#: language -> key -> template (``str.format`` fields in braces)
CATALOGUE: dict[str, dict[str, str]] = {
    "en": {
        # place changes (the place categories of pipeline.place)
        "place.corridor": "corridor",
        "place.room": "room",
        "place.door": "door",
        "place.stairs": "stairs",
        "place.stairs_up": "stairs going up",
        "place.stairs_down": "stairs going down",
        "place.elevator": "elevator",
        "place.outdoor": "outside",
        "place.other": "{category}",
        # the layout summary said with a room (sizes rounded to the metre)
        "layout.size": "about {width} by {depth} metres",
        "layout.opening": "an opening at {clocks} o'clock",
        "layout.openings": "openings at {clocks} o'clock",
        "list.and": "{first} and {last}",
        # the helmet itself
        "ready": "helmet ready",
        "simulation": "simulation mode",
        # a stage that cannot run on this helmet (said at start, after "ready")
        "stage.place": "place recognition off",
        "stage.layout": "room sizes off",
        "stopping": "navigation stopped",
        "sensor.lost": "{sensor} lost",
        "sensor.back": "{sensor} back",
        "sensor.camera": "camera",
        "sensor.imu": "motion sensor",
        "sensor.gps": "GPS",
        "board.battery_low": "battery low, {percent} percent",
        "board.too_hot": "helmet too hot",
        "board.disk_full": "recording disk full",
        "record.stopped": "recording stopped",
        # answers to the wearer
        "answer.where": "{place}, for {duration}",
        "answer.where_unknown": "place not known yet",
        "answer.nothing_yet": "nothing said yet",
        "answer.muted": "speech muted",
        "answer.unmuted": "speech on",
        "answer.volume": "volume {level}",
        "answer.verbosity.0": "urgent only",
        "answer.verbosity.1": "places only",
        "answer.verbosity.2": "places and rooms",
        "duration.seconds": "{n} seconds",
        "duration.minute": "1 minute",
        "duration.minutes": "{n} minutes",
        "speech.test": "omnihelm speech test",
    },
}


def text(key: str, language: str = "en", **fields: object) -> str:
    """The message ``key`` in ``language`` with ``fields`` filled in.

    Raises
    ------
    KeyError
        ``key`` is in no table (a programming error: every key is in ``"en"``).
    """
    table = CATALOGUE.get(language, CATALOGUE["en"])
    template = table.get(key)
    if template is None:
        template = CATALOGUE["en"][key]
    return template.format(**fields)


def join(items: list[str], language: str = "en") -> str:
    """``"2, 5 and 9"``: a spoken list."""
    if len(items) <= 1:
        return "".join(items)
    return text("list.and", language, first=", ".join(items[:-1]), last=items[-1])


def duration(seconds: float, language: str = "en") -> str:
    """``"40 seconds"``, ``"3 minutes"`` (rounded: the wearer wants the order of it)."""
    if seconds < 90:
        n = max(1, round(seconds)) if seconds < 10 else 5 * round(seconds / 5.0)
        return text("duration.seconds", language, n=n)
    minutes = int(round(seconds / 60.0))
    return text("duration.minute" if minutes == 1 else "duration.minutes", language, n=minutes)


def markdown_table(language: str = "en") -> str:
    """The catalogue as a Markdown table (the docs show it)."""
    rows = ["| key | said |", "|---|---|"]
    rows += [f"| `{k}` | {v} |" for k, v in CATALOGUE[language].items()]
    return "\n".join(rows) + "\n"


__all__ = ["CATALOGUE", "duration", "join", "markdown_table", "text"]
