"""Audio devices: speech input (text, WAV files, microphone) and speech output (pyttsx3, console).

Their configs, the ``speech_in`` and ``speech_out`` of a profile, are models in
``hardware/devices_config.py`` (``TextSpeechIn``, ``WavSpeechIn``, ``MicrophoneSpeechIn``,
``ConsoleSpeechOut``, ``Pyttsx3SpeechOut``: every key, its values and its default). The
factories take such a config as a plain dict, validate it and build the device:

``make_speech_input(config, clock=None)``
    ``backend``: ``text`` (default) | ``wav`` | ``microphone``; ``engine``: ``pocketsphinx``
    (default) | ``whisper`` | ``cascade`` | ``online``, and the engine's fields.

``make_speech_output(config, clock=None)``
    ``backend``: ``console`` (default) | ``pyttsx3``; ``sim_clock``: when true, the caller's
    ``clock`` makes a sentence last ``len(words) / 2.5`` s of that clock (lockstep runs);
    without it the clock is ignored and speech ends when the audio does.

A speech input's ``set_context(expecting)`` (``request`` | ``answer`` | ``clarify`` | None),
called by the dialogue behaviours before each listen, makes the grammar expect the answers to
what was just asked.

``clock`` is a callable returning seconds (sim time in lockstep runs). A bad config raises
``ConfigError`` (a ValueError) naming the key and what is allowed, e.g.
``speech_in.engine: 'alexa' is not one of pocketsphinx, whisper, cascade, online``.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import cache

from hardware.interfaces import SpeechInput, SpeechOutput

__all__ = ["make_speech_input", "make_speech_output"]


@cache
def _adapter(kind: str):
    from pydantic import TypeAdapter

    from hardware.devices_config import Devices

    return TypeAdapter(Devices.model_fields[kind].annotation)


def _make(kind: str, config: dict | None, clock: Callable[[], float] | None):
    from hardware.config import validate
    from hardware.devices_config import BuildContext

    config = validate(_adapter(kind), {} if config is None else config, None, (kind,))
    return config.make(BuildContext(clock=clock))


def make_speech_input(config: dict | None = None,
                      clock: Callable[[], float] | None = None) -> SpeechInput:
    """Build a SpeechInput from a profile's ``speech_in`` dict (see the module docstring)."""
    return _make("speech_in", config, clock)


def make_speech_output(config: dict | None = None,
                       clock: Callable[[], float] | None = None) -> SpeechOutput:
    """Build a SpeechOutput from a profile's ``speech_out`` dict (see the module docstring)."""
    return _make("speech_out", config, clock)
