"""The stop spotter: hears "stop" in whatever the person says, whenever they say it: beside
every listen (on the same audio), between listens and while the robot speaks. What it hears
goes to the safety guard through ``SpeechInput.on_stop``, not to the dialogue.

Text: the dialogue parser's intent. Audio: PocketSphinx's keyphrase search for "stop" on its
own decoder, so it does not disturb the recogniser's grammar. The threshold is set for a false
stop rather than a missed one: words that sound like it ("top", "shop") can trip it.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from hardware.audio.engines import condition, parse_intent
from hardware.interfaces import ConnectionFailed, DeviceFault, Heard

KEYPHRASE = "stop"
KWS_THRESHOLD = 1e-30  # PocketSphinx's keyphrase threshold: smaller hears more (and more wrongly)
SOURCE = "stop spotter"


class StopSpotter:
    def __init__(self, threshold: float = KWS_THRESHOLD) -> None:
        self.threshold = threshold
        self._decoder = None
        self._lock = threading.Lock()  # one decoder, used from the tick and worker threads

    def in_text(self, text: str) -> Heard | None:
        """``text`` as a stop (what the person typed or the recogniser heard), or None."""
        if text.strip() and parse_intent(text) == "stop":
            return Heard(text.strip(), 1.0, 0.0, SOURCE)
        return None

    def in_audio(self, pcm: np.ndarray) -> Heard | None:
        """A stop spotted in 16 kHz mono PCM, or None."""
        t0 = time.perf_counter()
        with self._lock:
            decoder = self._load()
            try:
                decoder.start_utt()
                decoder.process_raw(condition(pcm).tobytes(), full_utt=True)
                decoder.end_utt()
            except RuntimeError as exc:
                raise DeviceFault(f"{SOURCE}: pocketsphinx failed to decode: {exc}") from None
            hyp = decoder.hyp()
        if hyp is None or KEYPHRASE not in hyp.hypstr:
            return None
        return Heard(KEYPHRASE, 0.5, time.perf_counter() - t0, SOURCE)

    def _load(self):
        if self._decoder is None:
            try:
                import pocketsphinx
            except ImportError as exc:  # pragma: no cover - a declared dependency
                raise ConnectionFailed(f"pocketsphinx is not installed: {exc}") from None
            self._decoder = pocketsphinx.Decoder(loglevel="FATAL", keyphrase=KEYPHRASE,
                                                 kws_threshold=self.threshold)
        return self._decoder
