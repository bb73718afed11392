"""``handover bench dialogue``'s rooms: voices and rooms the recogniser was not tuned on
(issue 14). Every English espeak-ng voice of the command line's own (``gmw``) family with every
variant (``+m3``, ``+f2``, ``+klatt``, ``+whisper``, ``+croak`` ...), at rates from 110 to 230
words per minute and pitches spread over espeak-ng's range, each clip heard in one of
``acoustics.CONDITIONS`` (clean, noise at 20, 10 and 5 dB, reverberation, telephone band,
clipping).

The voices are split in two by a seeded shuffle: the *tuning* half is for trying changes on
(``HANDOVER_BENCH_DIALOGUE_HALF=tuning``), the *held-out* half, never listened to while tuning,
gives the headline figures. Figures per condition: commands fully right (intent and slots),
confident wrong objects, and the stop: recall of "stop" (alone and inside a sentence: "stop
stop", "wait stop", "stop it now") by the stop spotter beside the recogniser, and false stops in
the other speech, also per hour of it.
"""

from __future__ import annotations

import os
import random
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from app.bench.acoustics import CONDITIONS, RATE_HZ, condition
from behaviors.dialogue.behaviours import CHECK_BELOW

FAMILY = "gmw"  # espeak-ng's own voices (mbrola ones need mbrola)
SPLIT_SEED = 14
CLIP_SEED = 1400
STOP_PHRASES = ("stop", "stop stop", "wait stop", "stop it now", "stop please", "please stop")
RATES_WPM = (110, 230)
PITCH = (25, 75)  # espeak-ng's 0-99, 50 its default
CONFIDENT = CHECK_BELOW  # a request heard with this confidence is acted on without a check


def _espeak() -> str:
    exe = shutil.which("espeak-ng")
    if exe is None:
        raise RuntimeError("espeak-ng is not installed (apt-get install espeak-ng)")
    return exe


def voices() -> list[str]:
    """Every English voice of espeak-ng's own family, bare and with every variant, named by
    their files (espeak-ng takes an unknown variant silently: the bare voice)."""
    exe = _espeak()

    def listing(kind: str) -> list[str]:
        return subprocess.run([exe, f"--voices={kind}"], capture_output=True, text=True,
                              check=True, timeout=30).stdout.splitlines()[1:]

    bases = sorted({line.split()[1] for line in listing("en")
                    if len(line.split()) > 4 and line.split()[4].startswith(f"{FAMILY}/")})
    variants = sorted({line.split("!v/", 1)[1].strip() for line in listing("variant")
                       if "!v/" in line})
    variants = [v for v in variants if " " not in v]  # "Mr serious": no name for the -v flag
    return bases + [f"{b}+{v}" for b in bases for v in variants]


def split(all_voices: list[str], tuned: tuple[str, ...] = ()) -> tuple[list[str], list[str]]:
    """(tuning, held-out): the voices shuffled with a fixed seed and cut in two, the voices
    earlier work was ``tuned`` on always in the tuning half."""
    rest = sorted(set(all_voices) - set(tuned))
    random.Random(SPLIT_SEED).shuffle(rest)
    tuning = [v for v in all_voices if v in tuned]
    cut = max(0, len(all_voices) // 2 - len(tuning))
    return sorted(tuning + rest[:cut]), sorted(rest[cut:])


def clip_plan(commands: list[tuple], voice_list: list[str], n: int, seed: int = CLIP_SEED
              ) -> list[dict]:
    """``n`` clips: each a command (one in four a stop phrase) in a voice of ``voice_list``,
    at a random rate and pitch, heard in a condition (every condition equally often)."""
    rng = random.Random(seed)
    plan = []
    for i in range(n):
        if i % 4 == 3:
            text, table, ctxs = rng.choice(STOP_PHRASES), None, ["request", "answer"]
        else:
            text, table, _, _, ctxs = rng.choice(commands)
        plan.append({"text": text, "table": table, "contexts": ctxs,
                     "voice": rng.choice(voice_list),
                     "rate": rng.randint(*RATES_WPM), "pitch": rng.randint(*PITCH),
                     "condition": CONDITIONS[i % len(CONDITIONS)], "seed": seed + i})
    return plan


def synthesize(text: str, path: Path, voice: str, rate: int, pitch: int) -> None:
    from hardware.audio.outputs import synthesize_wav

    _espeak()  # (pyttsx3 has no pitch: the rooms need the command line)
    synthesize_wav(text, path, voice=voice, rate_wpm=rate, pitch=pitch)


ROBOT_SENTENCE = "Shall I bring you the red cup? I can see a red cup and a blue ball."
LEAD_INS = ("no not that one", "bring me the red cup", "hang on", "oh no")
ROBOT_LEVEL_DB = -6.0  # the robot's voice at the microphone, against the person's
NOISE_ONLY_S = 20.0  # of each noisy room with nobody talking, for the false stops


def babble_voices(tmp: Path) -> list[np.ndarray]:
    """The other people who talk in the babble rooms: four sentences in four voices."""
    from hardware.audio.wavio import read_wav

    out = []
    for k, text in enumerate(("what a nice day", "i will be there at five",
                              "the meeting is on tuesday", "could you open it")):
        path = tmp / f"babble{k}.wav"
        synthesize(text, path, ("en-gb", "en-us+f2", "en-029+m4", "en-us+f4")[k], 170, 50)
        out.append(read_wav(path)[0])
    return out


def over_the_robot(pcm: np.ndarray, robot: np.ndarray, rng: random.Random) -> np.ndarray:
    """``pcm`` heard while the robot talks: its voice from a random point of a sentence,
    ``ROBOT_LEVEL_DB`` under the person's."""
    x = np.asarray(pcm, np.float64)
    loop = np.tile(np.asarray(robot, np.float64), len(x) // max(len(robot), 1) + 2)
    start = rng.randrange(len(robot))
    voice = loop[start:start + len(x)]
    gain = np.sqrt(np.mean(x ** 2) / max(np.mean(voice ** 2), 1e-9)) * 10 ** (ROBOT_LEVEL_DB / 20)
    return np.clip(x + gain * voice, -32768, 32767).astype(np.int16)


def noise_only(name: str, seconds: float, rng: np.random.Generator, sources) -> np.ndarray:
    """``seconds`` of room ``name`` with nobody talking: its noise at the level it has under
    a talker of average loudness (None for a room without noise)."""
    parts = name.split("_")
    if parts[0] == "reverb":
        parts = parts[2:]
    if len(parts) != 2 or not parts[1].endswith("db"):
        return None
    talker = (rng.standard_normal(int(seconds * RATE_HZ)) * 2500.0).astype(np.int16)
    noisy = condition(talker, "_".join(parts), rng, sources).astype(np.float64) - talker
    return np.clip(noisy, -32768, 32767).astype(np.int16)


def measure(engine, spotter, plan: list[dict], meaning, intent_of, tables,
            progress=print) -> dict:
    """Synthesise, degrade and decode every clip of ``plan``: per condition, commands fully
    right, confident wrong objects, stop recall and false stops; stops said at the end of
    another sentence (two in five) and while the robot speaks (one in two) are counted again
    on their own; then the stop spotter's stream over ``NOISE_ONLY_S`` of each noisy room.
    ``meaning(text)`` is the (intent, kind, colour) a text means, ``intent_of(text)`` its
    intent, ``tables(text)`` a table that holds what it asks for."""
    from hardware.audio.wavio import read_wav

    per: dict[str, dict] = {c: {"right": 0, "total": 0, "wrong_object": 0, "requests": 0,
                                "checked": 0,
                                "stops": 0, "stops_heard": 0, "other": 0, "false_stops": 0,
                                "other_s": 0.0} for c in CONDITIONS}
    kinds = {k: {"stops": 0, "stops_heard": 0} for k in ("after_a_sentence", "over_the_robot")}
    misheard: list[str] = []
    confidences: list[tuple[float, bool]] = []  # (confidence, right) of every decode
    started = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="handover-rooms-") as tmp:
        babble_sources = babble_voices(Path(tmp))
        robot_path = Path(tmp) / "robot.wav"
        synthesize(ROBOT_SENTENCE, robot_path, "en", 175, 50)
        robot = read_wav(robot_path)[0]
        for i, clip in enumerate(plan):
            path = Path(tmp) / "clip.wav"
            synthesize(clip["text"], path, clip["voice"], clip["rate"], clip["pitch"])
            pcm, duration = read_wav(path)
            is_stop = intent_of(clip["text"]) == "stop"
            how = random.Random(clip["seed"])  # its own draws: the plan stays as it was
            ways = []
            if is_stop and how.random() < 0.4:
                ways.append("after_a_sentence")
                before = Path(tmp) / "before.wav"
                synthesize(how.choice(LEAD_INS), before, clip["voice"], clip["rate"],
                           clip["pitch"])
                pcm = np.concatenate([read_wav(before)[0], np.zeros(2400, np.int16), pcm])
            heard_in = condition(pcm, clip["condition"], np.random.default_rng(clip["seed"]),
                                 babble_sources)
            if is_stop and how.random() < 0.5:
                ways.append("over_the_robot")
                heard_in = over_the_robot(heard_in, robot, how)
            row = per[clip["condition"]]
            stop_heard = spotter.in_audio(heard_in) is not None
            table = clip["table"] or tables(clip["text"])
            for ctx in clip["contexts"]:
                engine.set_vocabulary([w for obj in table for w in obj])
                engine.set_context(ctx)
                heard = engine.recognize(heard_in)
                said, got = meaning(clip["text"]), meaning(heard.text)
                row["right"] += said == got
                row["total"] += 1
                if not ways:
                    confidences.append((heard.confidence, said == got))
                if said[0] == "request":
                    row["requests"] += 1
                    row["wrong_object"] += (got[0] == "request" and got[1:] != said[1:]
                                            and heard.confidence >= CONFIDENT)
                    row["checked"] += got[0] == "request" and heard.confidence < CONFIDENT
                if said != got and len(misheard) < 12:
                    misheard.append(f"{clip['text']!r} ({clip['voice']}, {clip['condition']}) "
                                    f"-> {heard.text!r}")
                stop_heard |= got[0] == "stop"
            if is_stop:
                row["stops"] += 1
                row["stops_heard"] += stop_heard
                for way in ways:
                    kinds[way]["stops"] += 1
                    kinds[way]["stops_heard"] += stop_heard
            else:
                row["other"] += 1
                row["false_stops"] += stop_heard
                row["other_s"] += duration
            if (i + 1) % 25 == 0 or i + 1 == len(plan):
                progress(f"rooms {i + 1}/{len(plan)} clips ({time.monotonic() - started:.0f} s)")
        noise = {}
        for k, name in enumerate(CONDITIONS):
            audio = noise_only(name, NOISE_ONLY_S, np.random.default_rng(CLIP_SEED + k),
                               babble_sources)
            if audio is None:
                continue
            stream = spotter.stream()
            hop = int(0.1 * RATE_HZ)
            stops = sum(stream.feed(audio[j:j + hop]) is not None
                        for j in range(0, len(audio), hop))
            noise[name] = {"false_stops": stops, "seconds": NOISE_ONLY_S}
        progress(f"rooms: the stop spotter over {NOISE_ONLY_S:.0f} s of {len(noise)} noisy "
                 f"rooms with nobody talking ({time.monotonic() - started:.0f} s)")
    return {"per_condition": per, "misheard": misheard, "stops_by_way": kinds,
            "noise_only": noise, "confidences": confidences}


def half_from_env() -> str:
    from app.errors import BadInput

    half = os.environ.get("HANDOVER_BENCH_DIALOGUE_HALF", "held_out")
    if half not in ("held_out", "tuning"):
        raise BadInput(f"HANDOVER_BENCH_DIALOGUE_HALF={half!r}: held_out or tuning")
    return half
