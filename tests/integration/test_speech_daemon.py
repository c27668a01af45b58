"""Speech under a running daemon: the audio device removed mid-run is detected, reported
(``error`` event, ``health``) and retried; earcons through the same player with a vibration
motor that is missing; ``omnihelm say`` with the same fake programs."""

from __future__ import annotations

from device.cli import main
from device.config import load_config
from device.daemon import FRAME, StageSlot
from device.runtime import run
from device.speaker import EspeakSpeaker
from tests.fakes.fake_audio import make_fake_audio

#: the simulated helmet, tiny frames, paced in real time (the speaker's processes take real time)
SIM = "sim:?building=1&walk=route&frames=40&fps=10&size=160x120&rate=1"
NOENV = {"OMNIHELM_CONFIG": "/nonexistent/omnihelm.toml"}


class Stairs:
    """A place stage that finds stairs on the first frame after ``go()``."""

    name = "place"

    def __init__(self):
        self.armed = False
        self.done = False

    def warm_up(self):
        pass

    def process(self, work):
        if self.armed and not self.done:
            self.done = True
            work.place_changed = True
            work.events.append(
                {"type": "place", "category": "stairs", "confidence": 0.95, "previous": None}
            )


class Wire:
    """The test's sink: pulls the device after the start's utterances played, puts it back once
    health said the speech failed."""

    name = "wire"

    def __init__(self, audio, stage):
        self.audio, self.stage = audio, stage
        self.events = []
        self.failed_health = None

    def emit(self, event, line):
        self.events.append(event)
        if event["type"] == "speech" and event["text"] == "simulation mode":  # said last at start
            if event["state"] == "finished":
                self.audio.set("snd", on=False)  # the headset unplugged under the daemon
                self.stage.armed = True
        if event["type"] == "health" and (event.get("speech") or {}).get("state") == "failed":
            if self.failed_health is None:
                self.failed_health = event["speech"]
                self.audio.set("snd")  # plugged back in

    def close(self):
        pass


def test_audio_device_removed_under_a_running_daemon(tmp_path):
    audio = make_fake_audio(tmp_path / "card")
    stage = Stairs()
    wire = Wire(audio, stage)
    config = load_config(
        {
            ("devices", "camera"): SIM,
            ("devices", "imu"): SIM,
            ("devices", "gps"): "",
            ("sinks", "stdout"): False,
            ("speech", "urgent_dwell_s"): 0.0,
            ("speech", "retry_s"): 0.2,
            ("daemon", "health_interval_s"): 60.0,  # the failure brings its own health event
        },
        env=NOENV,
    )
    session = run(
        config,
        extra_sinks=[wire],
        slots=[StageSlot("place", stage, FRAME)],
        speaker=lambda: EspeakSpeaker(audio.espeak, "en", which=audio.which),
    )
    assert session.stats.exit_status == 0
    speech = [(e["text"], e["state"]) for e in wire.events if e["type"] == "speech"]
    assert speech[:4] == [
        ("helmet ready", "started"),
        ("helmet ready", "finished"),
        ("simulation mode", "started"),
        ("simulation mode", "finished"),
    ]
    errors = [e for e in wire.events if e["type"] == "error" and e["source"] == "speech"]
    assert len(errors) == 1 and "audio open error" in errors[0]["message"]
    (started,) = [
        e
        for e in wire.events
        if e["type"] == "speech" and e["text"] == "stairs" and e["state"] == "started"
    ][:1]
    detected_s = (errors[0]["t_ns"] - started["t_ns"]) * 1e-9
    assert 0 <= detected_s <= 2.0  # issue 18: a failure to play detected within 2 s
    assert wire.failed_health["state"] == "failed"
    assert "audio open error" in wire.failed_health["error"]
    # retried once the device was back: the stairs were said after all
    assert ("stairs", "failed") in speech and ("stairs", "finished") in speech
    assert speech[-1] == ("navigation stopped", "started")


class Collect:
    name = "collect"

    def __init__(self, stage):
        self.stage = stage
        self.events = []

    def emit(self, event, line):
        self.events.append(event)
        if event["type"] == "speech" and event["text"] == "simulation mode":
            if event["state"] == "finished":
                self.stage.armed = True

    def close(self):
        pass


def test_earcons_and_a_missing_motor_under_a_running_daemon(tmp_path):
    from device.earcons import earcon_wav

    audio = make_fake_audio(tmp_path / "card")
    stage = Stairs()
    sink = Collect(stage)
    motor = tmp_path / "no-vibrator"
    config = load_config(
        {
            ("devices", "camera"): SIM,
            ("devices", "imu"): SIM,
            ("devices", "gps"): "",
            ("sinks", "stdout"): False,
            ("speech", "urgent_dwell_s"): 0.0,
            ("speech", "earcons"): True,
            ("haptic", "device"): str(motor),
            ("daemon", "health_interval_s"): 60.0,  # the motor's failure brings its own
        },
        env=NOENV,
    )
    session = run(
        config,
        extra_sinks=[sink],
        slots=[StageSlot("place", stage, FRAME)],
        speaker=lambda: EspeakSpeaker(audio.espeak, "en", which=audio.which),
    )
    assert session.stats.exit_status == 0  # a missing motor never stops the daemon
    errors = [e for e in sink.events if e["type"] == "error" and e["source"] == "haptic"]
    assert len(errors) == 1 and errors[0]["message"].startswith(f"opening vibration motor {motor}")
    (health,) = [e for e in sink.events if e["type"] == "health"][:1]
    assert health["speech"]["state"] == "ok" and health["speech"]["haptic"]["state"] == "failed"
    speech = [
        (e["text"], e["state"], e.get("earcon")) for e in sink.events if e["type"] == "speech"
    ]
    # the stairs: their tones then their word, one utterance through the fake aplay
    assert ("stairs", "started", "stairs") in speech and ("stairs", "finished", "stairs") in speech
    assert audio.said.count("-v en -s 175 -a 100 --stdout stairs") == 1
    assert len(earcon_wav("stairs")) in audio.played_bytes


def test_a_helmet_without_its_place_model_says_so_at_start(tmp_path):
    # the slots run() builds with no place model in the cache (stages.build_slots' reason)
    audio = make_fake_audio(tmp_path / "card")
    sink = Collect(Stairs())
    config = load_config(
        {
            ("devices", "camera"): SIM.replace("frames=40", "frames=20"),
            ("devices", "imu"): "",
            ("devices", "gps"): "",
            ("sinks", "stdout"): False,
            ("daemon", "health_interval_s"): 60.0,
        },
        env=NOENV,
    )
    reason = "no place model at /cache/place.npz: make it with 'omnihelm train --sim'"
    session = run(
        config,
        extra_sinks=[sink],
        slots=[StageSlot("place", None, FRAME, reason), StageSlot("layout", None, FRAME, "")],
        speaker=lambda: EspeakSpeaker(audio.espeak, "en", which=audio.which),
    )
    assert session.stats.exit_status == 0
    said = [e["text"] for e in sink.events if e["type"] == "speech" and e["state"] == "finished"]
    assert said[:3] == ["helmet ready", "simulation mode", "place recognition off"]


def test_stages_off_names_what_the_configuration_did_not_choose():
    from device.stages import LEFT_OUT, stages_off

    def slots(place, layout):
        return [
            StageSlot("odometry", object()),
            StageSlot("place", *place),
            StageSlot("layout", *layout),
        ]

    assert stages_off(slots((None, FRAME, "no place model"), (object(),))) == ["place"]
    assert stages_off(slots((None, FRAME, "no place model"), (None, FRAME, "no scipy"))) == [
        "place"
    ]
    assert stages_off(slots((object(),), (None, FRAME, "no calibration"))) == ["layout"]
    assert stages_off(slots((None, FRAME, LEFT_OUT), (None, FRAME, LEFT_OUT))) == []
    assert stages_off(slots((object(),), (object(),))) == []


def test_say_command_plays_or_says_why_not(tmp_path, monkeypatch, capsys):
    from device.earcons import earcon_wav

    audio = make_fake_audio(tmp_path / "card")
    monkeypatch.setenv("PATH", f"{audio.dir}:/usr/bin:/bin")
    monkeypatch.setenv("OMNIHELM_CONFIG", "/nonexistent/omnihelm.toml")
    assert main(["say", "hello", "there"]) == 0
    assert "said 'hello there' through" in capsys.readouterr().out
    assert audio.said == ["-v en -s 175 -a 100 --stdout hello there"]
    audio.set("snd", on=False)
    assert main(["say", "--output", "plughw:1,0"]) == 1
    err = capsys.readouterr().err
    assert "audio open error: No such file or directory" in err and "-D plughw:1,0" in err
    audio.set("snd")
    assert main(["say", "--earcon", "stairs up"]) == 0
    assert "said the stairs up tones through" in capsys.readouterr().out
    assert audio.last_wav == earcon_wav("stairs up")
    assert len(audio.said) == 2  # the tones alone: espeak-ng not run
    assert main(["say", "--earcon", "kitchen"]) == 2
    assert "earcon 'kitchen': unknown place kind" in capsys.readouterr().err
