"""The helmet's voice on its real output: run on the helmet with ``OMNIHELM_HW=1``, as the
``omnihelm`` user (the audio group). ``OMNIHELM_SPEECH_OUTPUT`` names the ALSA device (default
``default``). The installer listens: the phrase must be heard in the headset.
"""

from __future__ import annotations

import os
import threading

import pytest

from device.speaker import FINISHED, EspeakSpeaker

OUTPUT = os.environ.get("OMNIHELM_SPEECH_OUTPUT", "default")


def _say(speaker, text):
    done, result = threading.Event(), []
    speaker.say(text, rate=175, volume=100, on_end=lambda o, r: (result.append((o, r)), done.set()))
    assert done.wait(15.0)
    return result[0]


@pytest.mark.hardware
@pytest.mark.timeout(40)
def test_speech_plays_on_the_output_and_a_wrong_one_fails():
    speaker = EspeakSpeaker(output=OUTPUT)
    assert _say(speaker, "omnihelm hardware test") == (FINISHED, "")
    speaker.close()
    wrong = EspeakSpeaker(output="hw:CARD=NoSuchCard,DEV=0")
    outcome, reason = _say(wrong, "not heard")
    wrong.close()
    assert outcome == "failed" and "audio open error" in reason, reason
