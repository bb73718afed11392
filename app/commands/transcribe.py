"""``handover transcribe WAV [--objects ...] [--engine E] [--json]``: offline speech recognition
of a WAV file, then the dialogue parser on the text."""

from __future__ import annotations

import argparse

from app.commands.parse import (
    add_table_and_json_options,
    objects_arg,
    print_result,
    understand,
)
from app.errors import BadInput
from hardware.audio.engines import ENGINES, make_engine
from hardware.audio.wavio import AudioFileError, read_wav
from hardware.interfaces import HardwareError


def transcribe(path: str, objects: list | None, engine_name: str = "pocketsphinx") -> dict:
    """Decode ``path`` and parse the text (against ``objects``, None for no table); BadInput
    for an unusable file or engine."""
    try:
        pcm, _ = read_wav(path)
    except AudioFileError as exc:
        raise BadInput(str(exc)) from None
    try:
        engine = make_engine(engine_name, {"online": engine_name == "online"})
        engine.set_vocabulary([w for o in objects or () for w in (o.color, o.kind) if w])
        if hasattr(engine, "warm_up"):
            engine.warm_up()  # model loading is not decoding time
        heard = engine.recognize(pcm)
    except (HardwareError, ValueError) as exc:
        raise BadInput(f"{path}: {exc}") from None
    result = {"text": heard.text}
    result.update(understand(heard.text, objects))
    result["decode_s"] = round(heard.decode_s, 4)
    return result


def run(args: argparse.Namespace) -> int:
    objects = objects_arg(args.objects)
    print_result(transcribe(args.wav, objects, args.engine), args.json, objects is not None)
    return 0


def register(subparsers) -> None:
    description = (__doc__ or "").split(":", 1)[-1].strip().replace("``", "")
    p = subparsers.add_parser("transcribe", help="recognise a WAV file offline, then parse it",
                              description=description)
    p.add_argument("wav", help="a WAV file (PCM, 8-192 kHz; resampled to 16 kHz)")
    p.add_argument("--engine", default="pocketsphinx", choices=[e for e in ENGINES
                                                               if e != "online"],
                   help="speech engine (default: pocketsphinx grammar)")
    add_table_and_json_options(p)
    p.set_defaults(func=run)
