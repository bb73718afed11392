"""``handover say TEXT [--out WAV] [--voice V] [--rate WPM]``: speak a sentence, or write it
to a WAV file. Without espeak-ng or a sound device the sentence goes to the console."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from app.errors import BadInput
from hardware.audio.outputs import Pyttsx3SpeechOutput
from hardware.interfaces import HardwareError


def run(args: argparse.Namespace) -> int:
    text = args.text.strip()
    if not text:
        raise BadInput("say: nothing to say (empty TEXT)")
    out = Pyttsx3SpeechOutput(voice=args.voice, rate_wpm=args.rate, fallback=args.out is None)
    if args.out:
        target = Path(args.out)
        if not target.parent.is_dir():
            raise BadInput(f"--out: directory {target.parent} does not exist")
        try:
            out.save(text, target)
        except HardwareError as exc:
            raise BadInput(f"say: cannot write {target}: {exc}") from None
        print(f"wrote {target}")
        return 0
    try:
        out.connect()
    except HardwareError as exc:  # fallback=True makes this rare; keep the message clear
        raise BadInput(f"say: {exc}") from None
    for warning in out.warnings:
        print(f"handover: {warning}", file=sys.stderr)
    out.say(text)
    progress = out.wait(timeout_s=60.0)
    out.disconnect()
    return 0 if not progress.errors else 1


def register(subparsers) -> None:
    p = subparsers.add_parser("say", help="speak a sentence (or write it to a WAV file)",
                              description=(__doc__ or "").split(":", 1)[-1].strip().replace("``", ""))
    p.add_argument("text", help="the sentence")
    p.add_argument("--out", default=None, help="write a WAV file instead of playing")
    p.add_argument("--voice", default=None, help="espeak-ng voice, e.g. en-us, en-gb")
    p.add_argument("--rate", type=int, default=None, help="words per minute")
    p.set_defaults(func=run)
